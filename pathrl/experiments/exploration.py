"""Reproduce the PPS paper (Hollenstein et al., "How does explicit exploration influence Deep
Reinforcement Learning?"): Table 2 (coverage) and Figure 3 (returns), from one resumable command.

``pathrl reproduce exploration [--seeds 11] [--steps 100000] [--jobs N] [--quick]`` calls
:func:`reproduce`. Every (method, exploring starts, seed) run is one
:class:`~pathrl.experiments.runner.Job`; finished jobs are skipped on a rerun. The methods:

- PPO, DDPG and SAC (Stable Baselines 2 settings, :mod:`pathrl.rl.agents`), for ``steps`` env
  steps of 100-step episodes, without and with exploring starts (:func:`run_online`). Coverage is
  over every state visited in training (:class:`~pathrl.rl.callbacks.StateRecorder`).
- PPS: an LQR-RRT of ``steps`` env steps, all of whose transitions train SAC offline for as many
  gradient steps as online SAC makes (:func:`run_pps`). Coverage is over the tree's states.
- Extensions, not in the paper (:data:`EXTENSIONS`): "PPS + fine-tuning" (``"pps_ft"``: PPS, then
  ``steps`` more of online SAC) and "PPS, SB3 nets" (``"pps_sb3"``: PPS with SAC at SB3's default
  settings, [256, 256] networks and batch 256, for the same number of gradient steps), with its
  control "SAC, SB3 nets" (``"sac_sb3"``: online SAC at those settings, no exploring starts), which
  tells the planner's data from the bigger networks. "PPS + fine-tuning" interacts with the env
  for ``steps`` after the tree's ``steps``, so its control is "SAC, twice the steps"
  (``"sac_2x"``: online SAC at the paper's settings for ``2 * steps``), which tells the planner's
  data from the longer training. Add them to a finished reproduction with
  ``reproduce(methods=METHODS + EXTENSIONS)`` into the same folder.

Each run's score (Figure 3) is the mean return of 10 deterministic evaluation episodes from
(0, 0), 10 learning episodes apart at the end of training (:mod:`pathrl.analysis.evaluation`);
for PPS the 10 episodes are taken at 10 checkpoints as far apart in gradient steps.

This module runs the jobs; :mod:`pathrl.experiments.exploration_report` writes what they found
(:func:`~pathrl.experiments.exploration_report.write_outputs`: the tables, claims, plots and
README), which :func:`reproduce` calls when its jobs are done.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
import time
import warnings
from pathlib import Path

import numpy as np

from pathrl._checks import check_int
from pathrl.config import budget, quick_mode
from pathrl.experiments.runner import Job, code_provenance, load_result, run_jobs
from pathrl.resources import results_dir
from pathrl.rl.backends import BACKENDS, FUSED, ONLINE_BACKENDS, backend_of, check_backend
from pathrl.rl.callbacks import progress_callbacks

#: Table 2 of the PPS paper: final coverage (percent of visited bins) by (method, exploring starts).
PAPER_COVERAGE = {
    ("ddpg", False): 15.5,
    ("ppo", False): 20.8,
    ("sac", False): 20.4,
    ("pps", False): 79.3,
    ("ddpg", True): 59.0,
    ("ppo", True): 60.9,
    ("sac", True): 61.0,
}

#: The paper's methods, in the order of Table 2's columns.
METHODS = [
    ("ddpg", False),
    ("ppo", False),
    ("sac", False),
    ("pps", False),
    ("ddpg", True),
    ("ppo", True),
    ("sac", True),
]
ONLINE = ("ppo", "ddpg", "sac")
#: Our extensions of PPS, and their controls (module docstring).
EXTENSIONS = [("pps_ft", False), ("pps_sb3", False), ("sac_sb3", False), ("sac_2x", False)]
PPS_METHODS = ("pps", "pps_ft", "pps_sb3")
#: Online methods at other settings than the paper's: method -> (algo, preset, env steps as a
#: multiple of the reproduction's ``steps``).
ONLINE_VARIANTS = {"sac_sb3": ("sac", "sb3", 1), "sac_2x": ("sac", "sb2", 2)}
#: Figure 3's comparisons: (method, the SAC it must beat, without exploring starts).
BASELINES = [("pps", "sac"), ("pps_ft", "sac"), ("pps_ft", "sac_2x"), ("pps_sb3", "sac"), ("pps_sb3", "sac_sb3")]
_ALL = METHODS + EXTENSIONS

#: Settings of the code the PPS paper ran (Stable Baselines 2, commit 259f278) that are not
#: constructor arguments of an SB3 agent, so the "sb2" presets cannot carry them: the paper
#: configuration's jobs do (:func:`make_jobs`, ``sb2_settings=True``; issue 16, item 3).
#: SB2 and the gym of its day had one ``done`` flag, so a time-limit end was a terminal state
#: for all three (``timeout_as_terminal``, :class:`~pathrl.rl.agents.TimeoutAsTerminal`), and
#: SB2's DDPG clipped the observation its networks saw to ±5 (``obs_clip``).
SB2_JOB_SETTINGS = {
    # ppo2.py lines 511-519: GAE's nextnonterminal = 1 - done, so no bootstrap past a time limit
    "ppo": {"timeout_as_terminal": True},
    # ddpg.py line 919: _store_transition(obs, action, reward, new_obs, done, info); line 410:
    # target_q = rewards + (1 - terminals) * gamma * Q'; lines 201-202 observation_range=(-5., 5.)
    # and lines 356-359 tf.clip_by_value(normalize(obs, obs_rms), *observation_range)
    "ddpg": {"timeout_as_terminal": True, "obs_clip": 5.0},
    # sac/sac.py line 429: replay_buffer_add(obs_, action, reward_, new_obs_, done, info)
    "sac": {"timeout_as_terminal": True},
}

#: PPS's offline gradient budget in the paper configuration, in gradient steps per transition of its
#: tree: 3, so 3e5 for the paper's LQR-RRT of 1e5 transitions. The paper gives no number. The rule
#: is a fixed budget, chosen on seeds 0-10 (``ablations/pps_budget``: of 1e5, 3e5 and 1e6, the one
#: whose lead over SAC excluded 0 there) and tested before adoption on the 22 held-out seeds 11-32,
#: where it beat SAC by +18.1 [+1.1, +27.9]. The critic rule (stop once Q(s0) changes by less than 1%
#: over 1e4 steps) did not hold (-8.7 [-24.7, +4.1]). The first reproduction's budget, as many
#: as online SAC makes (99,900, :func:`pathrl.rl.pps.pps_gradient_steps`), stays
#: ``sb2_settings=False``'s.
PPS_GRADIENT_STEPS_PER_TRANSITION = 3

#: Env steps of a quick reproduction (``--quick``): every method's code path, tables and plots in
#: under a minute (issue 15: 2000 steps took 312 s; 500 took 71 s under load 4-5).
QUICK_STEPS = 500

#: Evaluation protocol of Figure 3.
N_EVAL, EVAL_SPACING, EPISODE_STEPS = 10, 10, 100

#: The job arguments that do not change a result (kept out of the resume check).
_VOLATILE = ("progress",)


def method_label(algo: str, exploring_starts: bool = False) -> str:
    """A method's name in tables and plots: "SAC", "SAC + ES", "PPS", "PPS + fine-tuning"."""
    names = {
        "ppo": "PPO",
        "ddpg": "DDPG",
        "sac": "SAC",
        "sac_sb3": "SAC, SB3 nets",
        "sac_2x": "SAC, twice the steps",
        "pps": "PPS",
        "pps_ft": "PPS + fine-tuning",
        "pps_sb3": "PPS, SB3 nets",
    }
    if algo not in names:
        raise ValueError(f"algo must be one of {sorted(names)}, got {algo!r}")
    return names[algo] + (" + ES" if exploring_starts else "")


def job_name(algo: str, exploring_starts: bool, seed: int) -> str:
    return f"{algo}{'-es' if exploring_starts else ''}-s{seed:02d}"


def _coverage_fields(states, table_steps: int, counted: str) -> dict:
    """Coverage of every state a run visited (``states``, shape (N, 2)), on Table 2's grid of
    ``n_bins(table_steps)`` bins a dimension (141 for the paper's 1e5 steps; the same grid for every
    method of a reproduction): over the state box (``"coverage"``, its ``"occupancy"`` grid) and
    over the visited range (``"coverage_visited"``, :func:`~pathrl.analysis.coverage.visited_range_coverage`).
    A run that visits more states than ``table_steps`` (``sac_2x``, ``pps_ft``) also gets the
    coverage on its own grid, ``n_bins(N)`` (``"coverage_own_grid"``, ``"bins_own_grid"``). The
    raw states are kept as float32 (``"states"``); ``counted`` says which states they are."""
    from pathrl.analysis.coverage import coverage, n_bins, occupancy_grid, visited_range_coverage

    bins = n_bins(table_steps)
    fields = {
        "coverage": coverage(states, bins=bins),
        "coverage_visited": visited_range_coverage(states, bins=bins),
        "occupancy": occupancy_grid(states, bins=bins).astype(np.int32),
        "n_states": len(states),
        "bins": bins,
        "states_counted": counted,
        "states": np.asarray(states, dtype=np.float32),
    }
    own = n_bins(len(states))
    if own != bins:
        fields.update(coverage_own_grid=coverage(states, bins=own), bins_own_grid=own)
    return fields


def _agent_overrides(overrides: dict | None) -> dict:
    """A copy of a job's ``overrides`` (JSON: lists and numbers), checked to be a dict."""
    if overrides is None:
        return {}
    if not isinstance(overrides, dict):
        raise ValueError(f"overrides must be a dict of agent constructor arguments, got {overrides!r}")
    import copy

    return copy.deepcopy(overrides)


def overrides_record(overrides: dict | None):
    """``overrides`` as a result records them: JSON values, classes by name."""
    if not overrides:
        return None
    return json.loads(json.dumps(overrides, default=lambda o: getattr(o, "__name__", repr(o))))


def _score_fields(evaluations: list[dict]) -> dict:
    from pathrl.analysis.evaluation import summarize_run

    summary = summarize_run(evaluations)
    return {**summary, "evaluations": evaluations}


def _eval_env():
    from pathrl.envs.double_integrator import DoubleIntegratorEnv

    return DoubleIntegratorEnv(exploring_starts=False)


def run_online(
    algo: str,
    exploring_starts: bool,
    seed: int,
    steps: int,
    preset: str = "sb2",
    n_eval: int = N_EVAL,
    eval_spacing: int = EVAL_SPACING,
    progress: bool = False,
    noise_sigma: float | None = None,
    timeout_as_terminal: bool = False,
    method: str | None = None,
    obs_clip: float | None = None,
    overrides: dict | None = None,
    backend: str | None = None,
    init: str | None = None,
    sac_algorithm: str | None = None,
    es_at_rest: bool = False,
) -> dict:
    """One run of PPO, DDPG or SAC for ``steps`` env steps (one job of the reproduction).

    Returns the coverage of the visited states (and their occupancy grid), the Figure 3 score
    from evaluation episodes after the scheduled training episodes, the training episode returns
    and the time per env step. Two ablations of the settings: ``noise_sigma`` gives DDPG Gaussian
    action noise (the SB2 preset has none), and ``timeout_as_terminal`` trains on SB2's view of
    a time-limit end as a terminal state (:class:`~pathrl.rl.agents.TimeoutAsTerminal`). Two more
    (the ablations of :mod:`pathrl.experiments.exploration_ablations`): ``obs_clip`` clips the
    observation to ±``obs_clip`` inside the networks, as SB2's DDPG did
    (:class:`~pathrl.rl.agents.ClippedObservation`), and ``overrides`` replaces constructor
    arguments of the agent (e.g. ``{"batch_size": 256}``; ``policy_kwargs`` are merged).
    ``method`` names the result's method in the tables: ``algo`` by default, or a key of
    :data:`ONLINE_VARIANTS` that matches ``algo`` and ``preset`` (``"sac_sb3"``, ``"sac_2x"``; the
    caller gives ``steps`` already multiplied, as :func:`make_jobs` does). ``backend`` is
    ``"sb3"``, ``"sbx"``, ``"fused"`` (:mod:`pathrl.rl.fused`: env, buffer and update in one
    compiled loop; the "sb2" preset only) or None, the faster one installed
    (:func:`pathrl.rl.backends.default_backend`); the result records the one used. ``init="sb2"``
    initialises the networks as SB2 did (on SB3: its ``tf.layers.dense`` init on every torch layer;
    on the fused backend, SAC or DDPG: their ``net_init``, for DDPG SB2's DDPG networks, init and
    the critic's late action input; :mod:`pathrl.rl.initialisation`); the result records it when given.
    ``sac_algorithm="sb2"`` trains SB2's SAC (SAC v1: a state-value network and its target beside
    the two Q networks) in place of SB3's (SAC v2, which every backend runs by default): the fused
    SAC's ``algorithm`` (:mod:`pathrl.rl.fused.sac`), so on the fused backend and for SAC only
    (:func:`check_sac_algorithm`); the result records it when given. ``es_at_rest`` reads the
    paper's exploring starts ("the initial state ... is sampled uniformly") as a position uniform
    over the box and the robot at rest (:data:`pathrl.rl.fused.env.ES_AT_REST`), on the fused
    backend and with ``exploring_starts`` only; the result records it when set.
    """
    from pathrl.analysis.evaluation import evaluation_schedule
    from pathrl.rl.initialisation import check_init

    if algo not in ONLINE:
        raise ValueError(f"algo must be one of {ONLINE}, got {algo!r}")
    if method is not None and ONLINE_VARIANTS.get(method, ())[:2] != (algo, preset):
        raise ValueError(
            f"method must be None or a variant of algo={algo!r} at preset={preset!r} "
            f"(one of {ONLINE_VARIANTS}), got {method!r}"
        )
    steps = check_int("steps", steps, low=EPISODE_STEPS)
    agent_kw = _agent_overrides(overrides)
    if noise_sigma is not None:
        if algo != "ddpg":
            raise ValueError(f"noise_sigma is for DDPG, got algo={algo!r}")
        from pathrl.rl.agents import gaussian_noise

        agent_kw["action_noise"] = gaussian_noise(noise_sigma, 1)
    backend = check_backend(backend, algo, steps, allowed=_online_backends(preset))
    check_init(init, backend, algo)
    check_sac_algorithm(sac_algorithm, backend, algo)
    if not isinstance(es_at_rest, bool):
        raise ValueError(f"es_at_rest must be True or False, got {es_at_rest!r}")
    if es_at_rest and not (exploring_starts and backend == FUSED):
        raise ValueError(f"es_at_rest=True needs exploring_starts=True and backend='fused', got "
                         f"exploring_starts={exploring_starts!r}, backend={backend!r}")
    schedule = evaluation_schedule(steps // EPISODE_STEPS, n_eval, eval_spacing)
    settings = dict(algo=algo, exploring_starts=bool(exploring_starts), seed=seed, steps=steps, preset=preset,
                    timeout_as_terminal=bool(timeout_as_terminal), obs_clip=obs_clip, agent_kw=agent_kw,
                    schedule=schedule, progress=progress)
    started_at = time.time()
    if backend == FUSED:
        trained = _train_fused(**settings, init=init, sac_algorithm=sac_algorithm, es_at_rest=es_at_rest)
    else:
        trained = _train_sb(**settings, backend=backend, init=init)
    seconds = trained["seconds"]
    return {
        "algo": method or algo,
        "exploring_starts": bool(exploring_starts),
        "seed": seed,
        "steps": steps,
        "preset": preset,
        "backend": trained["backend"],
        "noise_sigma": noise_sigma,
        "timeout_as_terminal": bool(timeout_as_terminal),
        "obs_clip": obs_clip,
        "overrides": overrides_record(overrides),
        **({"init": init} if init is not None else {}),
        **({"sac_algorithm": sac_algorithm} if sac_algorithm is not None else {}),
        **({"es_at_rest": True} if es_at_rest else {}),
        **({"compile_seconds": trained["compile_seconds"]} if "compile_seconds" in trained else {}),
        # PPO collects whole 128-step rollouts, so it may run a few steps past ``steps``
        **_coverage_fields(trained["states"][:steps], steps // ONLINE_VARIANTS.get(method, (0, 0, 1))[2], "training"),
        **_score_fields(trained["evaluations"]),
        "episode_returns": np.asarray(trained["episode_returns"]),
        "train_seconds": seconds,
        "seconds_per_step": seconds / steps,
        "started_at": started_at,
        "finished_at": time.time(),
    }


#: :func:`run_online`'s ``sac_algorithm``: None, the backend's own SAC (SB3's SAC v2 on all three);
#: "sb2", SB2's SAC v1 (the fused SAC's ``algorithm="sb2"``).
SAC_ALGORITHMS = (None, "sb2")


def check_sac_algorithm(sac_algorithm: str | None, backend: str, algo: str) -> str | None:
    """``sac_algorithm`` if it is one of :data:`SAC_ALGORITHMS` and ``backend`` runs it for
    ``algo`` (SB2's SAC v1: the fused backend's SAC only), else a ValueError."""
    if sac_algorithm not in SAC_ALGORITHMS:
        raise ValueError(f"sac_algorithm must be one of {list(SAC_ALGORITHMS)}, got {sac_algorithm!r}")
    if sac_algorithm is None:
        return None
    if algo != "sac":
        raise ValueError(f"sac_algorithm={sac_algorithm!r} is SAC's, got algo={algo!r}")
    if backend != FUSED:
        raise ValueError(f"sac_algorithm={sac_algorithm!r} (SB2's SAC v1) runs on backend='fused' only, got "
                         f"backend={backend!r}, whose SAC is SB3's (v2)")
    return sac_algorithm


def _online_backends(preset: str) -> tuple:
    """The backends of an online run at ``preset``: the fused loop carries the sb2 preset only."""
    return ONLINE_BACKENDS if preset == "sb2" else BACKENDS


def _train_sb(algo, exploring_starts, seed, steps, preset, timeout_as_terminal, obs_clip, agent_kw, schedule,
              progress, backend, init) -> dict:
    """:func:`run_online`'s training on SB3 or sbx: ``model.learn`` with the state recorder and
    the Figure 3 evaluator as callbacks."""
    import gymnasium as gym

    from pathrl.analysis.evaluation import evaluate_episode
    from pathrl.rl.agents import TimeoutAsTerminal, make_agent
    from pathrl.rl.callbacks import EpisodeEvaluator, StateRecorder

    env = gym.make("pathrl/DoubleIntegrator-v0", exploring_starts=exploring_starts)
    if timeout_as_terminal:
        env = TimeoutAsTerminal(env)
    model = make_agent(algo, env, preset=preset, seed=seed, backend=backend, obs_clip=obs_clip, init=init, **agent_kw)
    eval_env = _eval_env()
    recorder = StateRecorder()
    evaluator = EpisodeEvaluator(lambda m: evaluate_episode(m, eval_env), schedule)
    t0 = time.perf_counter()
    model.learn(steps, callback=[recorder, evaluator, *progress_callbacks(progress)])
    return {"seconds": time.perf_counter() - t0, "backend": backend_of(model), "states": recorder.states,
            "evaluations": evaluator.results, "episode_returns": evaluator.episode_returns}


def _train_fused(algo, exploring_starts, seed, steps, preset, timeout_as_terminal, obs_clip, agent_kw, schedule,
                 progress, init, sac_algorithm=None, es_at_rest=False) -> dict:
    """:func:`run_online`'s training on the fused backend (:mod:`pathrl.rl.fused`): the same
    states, evaluations and episode returns, from one compiled loop; ``init`` ("sb2", which
    :func:`run_online` has checked, or None) becomes the fused SAC's or DDPG's ``net_init``, and
    ``sac_algorithm`` ("sb2", checked too, or None) the fused SAC's ``algorithm``, and ``es_at_rest``
    the env's :data:`~pathrl.rl.fused.env.ES_AT_REST` starts."""
    from pathrl.rl import fused
    from pathrl.rl.fused.env import ES_AT_REST
    from pathrl.rl.fused.loop import train

    starts = ES_AT_REST if es_at_rest else exploring_starts
    agent = fused.make(algo, preset, exploring_starts=starts, timeout_as_terminal=timeout_as_terminal,
                       obs_clip=obs_clip, **agent_kw)
    if init is not None:  # run_online checked it (check_init): the fused SAC's or DDPG's net_init
        agent = dataclasses.replace(agent, net_init=init)
    if sac_algorithm is not None:  # run_online checked it (check_sac_algorithm): SB2's SAC v1
        agent = dataclasses.replace(agent, algorithm=sac_algorithm)
    t0 = time.perf_counter()
    out = train(agent, seed, steps, eval_episodes=schedule, progress=progress)
    return {"seconds": time.perf_counter() - t0, "backend": "fused", "states": out["states"],
            "evaluations": out["evaluations"], "episode_returns": out["episode_returns"],
            "compile_seconds": out["compile_seconds"]}


def run_pps(
    seed: int,
    steps: int,
    finetune_steps: int = 0,
    horizon: int = 10,
    preset: str = "sb2",
    n_eval: int = N_EVAL,
    eval_spacing: int = EVAL_SPACING,
    progress: bool = False,
    method: str = "pps",
    overrides: dict | None = None,
    backend: str | None = None,
    timeout_as_terminal: bool = False,
    gradient_steps: int | None = None,
    init: str | None = None,
    sac_algorithm: str | None = None,
    finetune_starts: str | None = None,
) -> dict:
    """One PPS run: an LQR-RRT of ``steps`` transitions, SAC trained on all of them offline for as
    many gradient steps as online SAC makes in ``steps`` (or ``gradient_steps``), evaluated at
    checkpoints.

    With ``finetune_steps > 0`` ("PPS + fine-tuning") the agent then trains online for that many
    steps and is evaluated as the online methods are, after its last training episodes.
    ``method`` names the result's method in the tables (``"pps"``, ``"pps_ft"``, ``"pps_sb3"``).
    ``overrides`` replaces SAC's constructor arguments (an ablation: e.g. ``{"batch_size": 256}``).
    ``backend`` is SAC's, for the offline training and the fine-tuning: "sb3", "sbx" (SB3's API,
    :mod:`pathrl.rl.pps`), "fused" (:mod:`pathrl.rl.fused.pps`: the fused SAC, the "sb2" preset only,
    its offline steps compiled in chunks and its fine-tuning the fused loop), or None, the faster of
    SB3 and sbx installed (never fused, so jobs without a backend keep theirs); the result records
    the one used. ``timeout_as_terminal`` fine-tunes on SB2's view of a time-limit end (the tree has
    no time limit). ``init`` and ``sac_algorithm`` are :func:`run_online`'s (``init="sb2"``: SB2's
    layer init, on SB3 or fused; ``sac_algorithm="sb2"``: SB2's SAC v1, fused only); the result
    records them when given. ``finetune_starts="tree"`` starts every fine-tuning episode at a state of
    the tree, drawn uniformly (fused only; the evaluations still start at (0, 0)): the planner steered
    the simulator from each of them, so the simulator can be reset there, as a real robot cannot be
    to a uniform exploring start. The result records it when given.
    """
    from pathrl.analysis.evaluation import evaluation_schedule
    from pathrl.planning.rrt import grow_lqr_rrt
    from pathrl.rl.initialisation import check_init
    from pathrl.rl.pps import pps_gradient_steps

    steps = check_int("steps", steps, low=EPISODE_STEPS)
    finetune_steps = check_int("finetune_steps", finetune_steps, low=0)
    if method not in PPS_METHODS:
        raise ValueError(f"method must be one of {PPS_METHODS}, got {method!r}")
    # None keeps the faster of SB3 and sbx (the jobs' default); "fused" only when asked
    backend = check_backend(backend, "sac", steps, allowed=ONLINE_BACKENDS if backend is not None else BACKENDS)
    check_init(init, backend, "sac")
    check_sac_algorithm(sac_algorithm, backend, "sac")
    if finetune_starts not in (None, "tree"):
        raise ValueError(f"finetune_starts must be None or 'tree', got {finetune_starts!r}")
    if finetune_starts is not None and (backend != FUSED or not finetune_steps):
        raise ValueError(f"finetune_starts='tree' needs backend='fused' and finetune_steps > 0, got "
                         f"backend={backend!r}, finetune_steps={finetune_steps}")
    agent_kw = _agent_overrides(overrides)
    if backend == FUSED:
        from pathrl.rl import fused

        fused.make("sac", preset, **agent_kw)  # what the fused SAC cannot express fails before the tree grows
    started_at, t0 = time.time(), time.perf_counter()
    dataset = grow_lqr_rrt(steps, seed=seed, horizon=horizon, progress=progress)
    rrt_seconds = time.perf_counter() - t0
    n_grad = pps_gradient_steps(steps, preset) if gradient_steps is None else check_int(
        "gradient_steps", gradient_steps, low=EPISODE_STEPS)
    # the checkpoints sit where online SAC's evaluation episodes would: eval_spacing episodes
    # (of EPISODE_STEPS gradient steps each) apart, the last one at the end.
    schedule = evaluation_schedule(max(1, n_grad // EPISODE_STEPS), n_eval, eval_spacing)
    checkpoints = [n_grad - (schedule[-1] - e) * EPISODE_STEPS for e in schedule] if n_grad else []
    ft_schedule = (evaluation_schedule(max(1, finetune_steps // EPISODE_STEPS), n_eval, eval_spacing)
                   if finetune_steps else [])
    train = _pps_fused if backend == FUSED else _pps_sb
    more = {} if finetune_starts is None else {"finetune_starts": finetune_starts}
    trained = train(dataset, seed=seed, preset=preset, backend=backend, agent_kw=agent_kw, n_grad=n_grad,
                    checkpoints=checkpoints, finetune_steps=finetune_steps, ft_schedule=ft_schedule,
                    timeout_as_terminal=timeout_as_terminal, init=init, sac_algorithm=sac_algorithm,
                    progress=progress, **more)
    evaluations, episode_returns = trained["evaluations"], []
    if finetune_steps:
        online_states = trained["online_states"][:finetune_steps]
        offline = _score_fields(evaluations) if evaluations else {}
        offline_fields = {
            "offline_" + k: v for k, v in offline.items() if k in ("score", "n_g2", "reaches_g2")
        }
        evaluations, episode_returns = trained["online_evaluations"], trained["episode_returns"]
    else:
        offline_fields, online_states = {}, np.zeros((0, 2))
    train_seconds = trained["train_seconds"]
    return {
        "algo": method,
        "exploring_starts": False,
        "seed": seed,
        "steps": steps,
        "finetune_steps": finetune_steps,
        "timeout_as_terminal": bool(timeout_as_terminal),
        "preset": preset,
        "backend": trained["backend"],
        **({"init": init} if init is not None else {}),
        **({"sac_algorithm": sac_algorithm} if sac_algorithm is not None else {}),
        **more,
        **({"compile_seconds": trained["compile_seconds"]} if "compile_seconds" in trained else {}),
        "gradient_steps": n_grad,
        # every state PPS visited: the tree's, then fine-tuning's online ones
        **_coverage_fields(np.concatenate([dataset.next_states, online_states]), steps,
                           "tree + online" if finetune_steps else "tree"),
        **_score_fields(evaluations),
        "episode_returns": np.asarray(episode_returns, dtype=np.float64),
        **offline_fields,
        "rrt_seconds": rrt_seconds,
        "train_seconds": train_seconds,
        "seconds_per_step": (rrt_seconds + train_seconds) / steps,
        "started_at": started_at,
        "finished_at": time.time(),
    }


def _pps_sb(dataset, seed, preset, backend, agent_kw, n_grad, checkpoints, finetune_steps, ft_schedule,
            timeout_as_terminal, init, sac_algorithm, progress) -> dict:
    """:func:`run_pps`'s training on SB3 or sbx (:mod:`pathrl.rl.pps`): the offline evaluations
    (``evaluations``), the fine-tuning's (``online_evaluations``, ``online_states``,
    ``episode_returns``) when ``finetune_steps``, ``train_seconds`` (the buffer's filling left out)
    and ``backend``. ``sac_algorithm`` is None here (:func:`check_sac_algorithm`)."""
    from pathrl.analysis.evaluation import evaluate_episode
    from pathrl.rl.callbacks import EpisodeEvaluator, StateRecorder
    from pathrl.rl.pps import fill_replay_buffer, finetune, make_pps_agent, train_offline

    init_kw = {"init": init} if init is not None else {}  # run_pps checked it (check_init)
    model = make_pps_agent(len(dataset), seed=seed, preset=preset, extra_buffer=finetune_steps, backend=backend,
                           **init_kw, **agent_kw)
    fill_replay_buffer(model, dataset)
    eval_env = _eval_env()
    evaluations: list[dict] = []

    def on_checkpoint(m, step):
        evaluations.append({**evaluate_episode(m, eval_env), "gradient_step": step})

    t1 = time.perf_counter()
    train_offline(model, n_grad, checkpoints, on_checkpoint, progress=progress)
    train_seconds = time.perf_counter() - t1
    out = {"evaluations": evaluations, "backend": backend_of(model)}
    if finetune_steps:
        import gymnasium as gym

        evaluator = EpisodeEvaluator(lambda m: evaluate_episode(m, eval_env), ft_schedule)
        from pathrl.rl.agents import TimeoutAsTerminal

        env = gym.make("pathrl/DoubleIntegrator-v0")
        if timeout_as_terminal:
            env = TimeoutAsTerminal(env)
        recorder = StateRecorder()
        t2 = time.perf_counter()
        finetune(model, env, finetune_steps, callback=[recorder, evaluator], progress=progress)
        train_seconds += time.perf_counter() - t2
        out.update(online_states=recorder.states, online_evaluations=evaluator.results,
                   episode_returns=evaluator.episode_returns)
    return {**out, "train_seconds": train_seconds}


def _pps_fused(dataset, seed, preset, backend, agent_kw, n_grad, checkpoints, finetune_steps, ft_schedule,
               timeout_as_terminal, init, sac_algorithm, progress, finetune_starts=None) -> dict:
    """:func:`run_pps`'s training on the fused backend (:mod:`pathrl.rl.fused.pps`), returning what
    :func:`_pps_sb` returns, and ``compile_seconds`` (the first offline chunk's and the first
    fine-tuning chunk's wall time, their compilations included). ``init`` ("sb2" or None) becomes the
    fused SAC's ``net_init``, ``sac_algorithm`` ("sb2" or None) its ``algorithm``; both checked by
    :func:`run_pps`; ``finetune_starts="tree"`` starts each fine-tuning episode at a state of the tree."""
    from pathrl.rl.fused import pps as fused_pps

    algo, carry = fused_pps.make_pps_sac(len(dataset), seed=seed, preset=preset, extra_buffer=finetune_steps,
                                         net_init=init, algorithm=sac_algorithm or "sb3", **agent_kw)
    carry = fused_pps.fill_buffer(carry, dataset)
    offline = fused_pps.train_offline(algo, carry, n_grad, checkpoints, progress=progress)
    out = {"evaluations": offline["evaluations"], "backend": FUSED, "train_seconds": offline["seconds"],
           "compile_seconds": offline["compile_seconds"]}
    if finetune_steps:
        online = fused_pps.finetune(algo, offline["carry"], finetune_steps, ft_schedule,
                                    timeout_as_terminal=timeout_as_terminal, progress=progress,
                                    starts=dataset.states if finetune_starts == "tree" else None)
        out.update(online_states=online["states"], online_evaluations=online["evaluations"],
                   episode_returns=online["episode_returns"], train_seconds=out["train_seconds"] + online["seconds"],
                   compile_seconds=out["compile_seconds"] + online["compile_seconds"])
    return out


def make_jobs(seeds, steps: int, methods=None, preset: str = "sb2", backend: str | None = None,
              sb2_settings: bool = True) -> list[Job]:
    """One job per (method, exploring starts, seed), seed by seed, so a partial run holds whole
    seeds; within a seed the slowest (SAC, PPS) come first, for load balance.

    With ``sb2_settings`` (the paper configuration) every online run at the "sb2" preset gets
    :data:`SB2_JOB_SETTINGS` too, "PPS + fine-tuning" fine-tunes as SB2's SAC would, and PPS at
    the "sb2" preset trains for :data:`PPS_GRADIENT_STEPS_PER_TRANSITION` gradient steps a transition;
    ``sb2_settings=False`` is the configuration of the first reproduction (SB3's handling of time
    limits, no observation clip), whose results are in ``results/exploration-round1``.

    ``backend`` ("sb3", "sbx", "fused" for the online runs with PPS on the faster of the other
    two, or None: the faster installed per algorithm) is resolved here, so
    each job names the one it runs on; an SB3 job keeps the arguments of earlier versions (no
    ``backend`` key), so the committed SB3 results resume."""
    methods = list(METHODS if methods is None else methods)
    for algo, es in methods:
        if algo not in ONLINE + PPS_METHODS + tuple(ONLINE_VARIANTS) or (algo not in ONLINE and es):
            raise ValueError(f"unknown method {(algo, es)!r}; choose from {_ALL}")
    order = {"sac_sb3": 0, "pps_sb3": 0, "sac_2x": 1, "sac": 2, "pps_ft": 2, "pps": 3, "ddpg": 4, "ppo": 5}
    methods.sort(key=lambda m: (order[m[0]], m[1]))
    jobs = []
    for seed in seeds:
        for algo, es in methods:
            if algo in ONLINE:
                kw = dict(algo=algo, exploring_starts=es, seed=seed, steps=steps, preset=preset)
                fn = "pathrl.experiments.exploration:run_online"
            elif algo in ONLINE_VARIANTS:
                base, variant_preset, factor = ONLINE_VARIANTS[algo]
                kw = dict(algo=base, exploring_starts=es, seed=seed, steps=factor * steps, preset=variant_preset,
                          method=algo)
                fn = "pathrl.experiments.exploration:run_online"
            else:
                kw = dict(
                    seed=seed,
                    steps=steps,
                    preset="sb3" if algo == "pps_sb3" else preset,
                    finetune_steps=steps if algo == "pps_ft" else 0,
                )
                if algo != "pps":  # plain PPS jobs keep the arguments of earlier versions (resume check)
                    kw["method"] = algo
                if algo == "pps_ft" and sb2_settings:
                    kw["timeout_as_terminal"] = SB2_JOB_SETTINGS["sac"]["timeout_as_terminal"]
                if sb2_settings and kw["preset"] == "sb2":
                    kw["gradient_steps"] = PPS_GRADIENT_STEPS_PER_TRANSITION * steps
                fn = "pathrl.experiments.exploration:run_pps"
            if sb2_settings and fn.endswith("run_online") and kw["preset"] == "sb2":
                kw.update(SB2_JOB_SETTINGS[kw["algo"]])
            base = kw.get("algo", "sac")  # PPS trains a SAC
            allowed = _online_backends(kw["preset"]) if fn.endswith("run_online") else BACKENDS
            # PPS trains offline from its tree, and the fused loop carries the sb2 preset only: with
            # --backend fused, those runs take the faster of SB3 and sbx
            chosen = check_backend(None if backend == FUSED and FUSED not in allowed else backend, base, kw["steps"],
                                   allowed=allowed)
            jobs.append(Job(job_name(algo, es, seed), fn, _with_backend(kw, chosen)))
    return jobs


def _with_backend(kwargs: dict, backend: str) -> dict:
    """A job's kwargs on ``backend``: no ``backend`` key for SB3 (as jobs were before backends)."""
    kwargs = {k: v for k, v in kwargs.items() if k != "backend"}
    if backend != "sb3":
        kwargs["backend"] = backend
    return kwargs


def _keep_finished_backends(jobs: list[Job], out: Path) -> list[Job]:
    """For ``backend=None``: a job whose result is in ``out`` keeps the backend that made it (a
    result without the record was made by SB3), so resuming never mixes settings in a job."""
    kept = []
    for job in jobs:
        try:
            old = json.loads((out / f"{job.name}.json").read_text()).get("job", {}).get("kwargs", {})
        except (OSError, ValueError):
            kept.append(job)
            continue
        kept.append(Job(job.name, job.fn, _with_backend(job.kwargs, old.get("backend", "sb3"))))
    return kept


def _check_resumable(jobs: list[Job], out: Path) -> None:
    """A finished result in ``out`` made with other settings must not pass for this run's."""
    for job in jobs:
        path = out / f"{job.name}.json"
        if not path.exists():
            continue
        try:
            old = json.loads(path.read_text()).get("job", {}).get("kwargs", {})
        except ValueError:
            continue  # unreadable: the runner treats it as unfinished and reruns it
        new = {k: v for k, v in job.kwargs.items() if k not in _VOLATILE}
        old = {k: v for k, v in old.items() if k not in _VOLATILE}
        if old != new:
            raise ValueError(
                f"{path} was made with {old}, this run asks for {new}: use another --out, or delete the old results"
            )


def warn_other_code(results: dict, out) -> int:
    """Warn, before a resume, that finished runs in ``out`` came from other ``pathrl/`` code than
    the checkout's (:func:`~pathrl.experiments.runner.code_provenance`): the runner keeps them,
    whatever code made them. Returns how many there are."""
    other = sum(r["jobs"] for r in code_provenance(results) if r["same_as_now"] is False)
    if other:
        warnings.warn(
            f"{other} finished run(s) in {out} were made by a commit whose pathrl/ differs from the code "
            "checked out now; they are kept, not rerun (README.md: 'Code that made the runs'). "
            "Delete their .json files to rerun them with this code.",
            stacklevel=2,
        )
    return other


def _clean_stale_temp_files(out: Path) -> None:
    """Remove the hidden temporary files a killed run leaves behind (see runner._atomic_write)."""
    for tmp in out.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def reproduce(
    seeds=None, steps=None, jobs=None, quick=False, out=None, methods=None, progress=True, report_only=False,
    backend=None, scheduler=None, sb2_settings=True,
) -> dict:
    """Run (or resume) the reproduction and write its tables, plots and README into ``out``.

    Defaults: the paper's 11 seeds and 1e5 steps into ``results/exploration``; with ``quick``
    (or ``PATHRL_QUICK=1``) 2 seeds and 500 steps into ``results/exploration-quick`` (a smoke run of
    every code path, under a minute: issue 15). ``jobs``
    processes run the jobs (joblib). ``methods`` defaults to the paper's (:data:`METHODS`); add
    :data:`EXTENSIONS` for ours. With ``report_only`` nothing runs: the outputs are written from
    the runs finished so far (for a look at a reproduction still in progress). Returns the
    summary written to ``summary.json``. ``backend`` ("sb3" or "sbx") runs every agent on that
    backend, "fused" the online runs of the sb2 preset on :mod:`pathrl.rl.fused` (the rest on the
    faster of the other two); None runs each on the fastest installed
    (:func:`pathrl.rl.backends.default_backend`: fused for the online runs of the paper's preset),
    and finished runs in ``out`` keep the backend that made them. ``scheduler`` runs the jobs on a
    Dask cluster (:func:`~pathrl.experiments.runner.run_jobs`: ``"local"`` for a ``LocalCluster`` of
    ``jobs`` workers, or a scheduler's address); the results come back here and are written into ``out``.
    ``sb2_settings`` (default) is the paper configuration, :data:`SB2_JOB_SETTINGS` included;
    False is the first reproduction's (:func:`make_jobs`).
    """
    from pathrl.experiments.exploration_report import write_outputs

    quick = bool(quick) or quick_mode()
    n_seeds = check_int("seeds", seeds, low=1) if seeds is not None else (2 if quick else budget(11, 2))
    steps = (
        check_int("steps", steps, low=EPISODE_STEPS)
        if steps is not None
        else (QUICK_STEPS if quick else budget(100_000, QUICK_STEPS))
    )
    n_jobs = 1 if jobs is None else check_int("jobs", jobs, low=1)
    out = Path(out) if out is not None else results_dir("exploration", quick)  # where the loaders read
    out.mkdir(parents=True, exist_ok=True)
    job_list = make_jobs(range(n_seeds), steps, methods, backend=backend, sb2_settings=sb2_settings)
    if backend is None:
        job_list = _keep_finished_backends(job_list, out)
    job_methods = list(METHODS if methods is None else methods)
    _check_resumable(job_list, out)
    if report_only:
        results = {j.name: load_result(out, j.name) for j in job_list}
        if not any(results.values()):
            raise ValueError(f"{out} holds no finished run of this reproduction: nothing to report (run it first)")
        return write_outputs(results, out, steps=steps, n_seeds=n_seeds)
    _clean_stale_temp_files(out)
    finished = {j.name: load_result(out, j.name) for j in job_list}
    n_done = sum(r is not None for r in finished.values())
    warn_other_code(finished, out)
    started = time.time()
    results = run_jobs(job_list, out, n_jobs=n_jobs, progress=progress, desc="exploration runs", finished=finished,
                       scheduler=scheduler)
    session = {
        "started": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)),
        "wall_seconds": time.time() - started,
        "jobs_run": len(job_list) - n_done,
        "n_jobs": n_jobs,
        "command": _command(n_seeds, steps, n_jobs, quick, out, extensions=any(m in EXTENSIONS for m in job_methods),
                            backend=backend, scheduler=scheduler, sb2_settings=sb2_settings),
    }
    _append_session(out, session)
    return write_outputs(results, out, steps=steps, n_seeds=n_seeds)


def _command(n_seeds, steps, n_jobs, quick, out, extensions: bool = False, backend=None, scheduler=None,
             sb2_settings=True) -> str:
    parts = [
        "pathrl",
        "reproduce",
        "exploration",
        "--seeds",
        str(n_seeds),
        "--steps",
        str(steps),
        "--jobs",
        str(n_jobs),
    ]
    if quick:
        parts.append("--quick")
    if extensions:
        parts.append("--extensions")
    if backend is not None:
        parts += ["--backend", backend]
    if not sb2_settings:
        parts.append("--round1-settings")
    if scheduler == "local":
        parts.append("--dask")
    elif isinstance(scheduler, str):
        parts += ["--scheduler", scheduler]
    parts += ["--out", str(out)]
    return shlex.join(parts)


def _append_session(out: Path, session: dict) -> None:
    from pathrl.experiments.runner import _atomic_write

    path = out / "sessions.json"
    try:
        sessions = json.loads(path.read_text())
    except (OSError, ValueError):
        sessions = []
    sessions.append(session)
    text = json.dumps(sessions, indent=1).encode()
    _atomic_write(path, lambda fh: fh.write(text))
