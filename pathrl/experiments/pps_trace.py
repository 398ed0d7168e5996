"""Why PPS learns slowly and unevenly: its critic and policy at (0, 0), traced over the offline
gradient steps.

PPS (PPS paper, Section 2) trains SAC on the LQR-RRT's transitions with no further env
interaction (:mod:`pathrl.rl.pps`). Nothing new corrects the critic's errors then: SAC's soft Q
is learned by bootstrapping from its own target network on a fixed dataset, the setting where
off-policy value estimates can drift away from the truth (offline RL). :func:`trace_pps` reruns
one PPS job exactly as the reproduction does (same tree, same seed, same gradient steps; see
:func:`pathrl.experiments.exploration.run_pps`) and, every ``every`` gradient steps, records:

- the critic's ``Q(s0, a)`` at ``s0 = (0, 0)`` for a few actions ``a`` in [-1, 1], beside the
  optimal discounted value ``V*(s0)`` (value iteration, :func:`pathrl.bellman.value_iteration`);
- the policy's mean and log-std at ``s0`` and SAC's entropy coefficient;
- one deterministic evaluation episode from ``s0``: its return and the goal it ends at.

:func:`plot_trace` draws the three. ``python -m pathrl.experiments.pps_trace --seed 2`` writes
``results/exploration/pps_trace/pps-trace-s02.{json,png}``; the reproduction's NOTES.md cites them.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from pathrl._checks import check_int
from pathrl.config import budget
from pathrl.resources import missing_results, results_dir

#: The actions at which the critic is probed.
PROBE_ACTIONS = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: The discount of the SB2 SAC settings (:mod:`pathrl.rl.agents`).
GAMMA = 0.99


def optimal_value(gamma: float = GAMMA, start=(0.0, 0.0)) -> float:
    """``V*(start)`` of the discounted double integrator by value iteration on the default grid
    (:func:`pathrl.bellman.discretise`): what SAC's soft Q at ``start`` would approach, up to its
    entropy bonus, if its critic converged to the optimum."""
    from pathrl.bellman import discretise, value_iteration

    mdp = discretise()
    result = value_iteration(mdp, gamma=gamma)
    return float(mdp.interpolate(result.values, np.asarray([start], dtype=np.float64))[0])


def probe(model, eval_env, state=(0.0, 0.0), actions=PROBE_ACTIONS) -> dict:
    """The critic, the policy and one deterministic episode of a SAC ``model`` at ``state``."""
    import torch as th

    from pathrl.analysis.evaluation import evaluate_episode
    from pathrl.rl.backends import sac_entropy_coef

    s = th.as_tensor(np.asarray([state], dtype=np.float32)).repeat(len(actions), 1)
    a = th.as_tensor(np.asarray(actions, dtype=np.float32)[:, None])
    with th.no_grad():
        q1, q2 = model.critic(s, a)
        mean, log_std, _ = model.actor.get_action_dist_params(s[:1])
    episode = evaluate_episode(model, eval_env)
    return {
        "q1": q1.ravel().tolist(),
        "q2": q2.ravel().tolist(),
        "policy_mean": float(mean.ravel()[0]),
        "policy_log_std": float(log_std.ravel()[0]),
        "ent_coef": sac_entropy_coef(model),
        "return": float(episode["return"]),
        "goal": episode["goal"],
        "final_state": episode["final_state"],
    }


def trace_pps(seed: int, steps: int = 100_000, every: int = 2500, horizon: int = 10, progress: bool = False) -> dict:
    """Rerun the PPS job of ``seed`` (``steps`` RRT transitions, then as many SAC gradient steps as
    online SAC makes) and :func:`probe` it every ``every`` gradient steps and at the end.

    Returns ``{"seed", "steps", "gradient_steps", "every", "actions", "v_star", "trace",
    "seconds"}``; ``trace`` holds one :func:`probe` dict per checkpoint, with its ``step``.
    Deterministic: the training is the reproduction's own (probing takes no gradient step).
    """
    from pathrl.envs.double_integrator import DoubleIntegratorEnv
    from pathrl.planning.rrt import grow_lqr_rrt
    from pathrl.rl.pps import fill_replay_buffer, make_pps_agent, pps_gradient_steps, train_offline

    seed = check_int("seed", seed, low=0)
    steps = check_int("steps", steps, low=100)
    every = check_int("every", every, low=1)
    t0 = time.perf_counter()
    dataset = grow_lqr_rrt(steps, seed=seed, horizon=horizon)
    model = make_pps_agent(len(dataset), seed=seed)
    fill_replay_buffer(model, dataset)
    n_grad = pps_gradient_steps(steps)
    marks = sorted(set(range(every, n_grad + 1, every)) | {n_grad})
    eval_env = DoubleIntegratorEnv()
    trace: list[dict] = []
    train_offline(
        model, n_grad, marks, lambda m, step: trace.append({"step": step, **probe(m, eval_env)}), progress=progress
    )
    return {
        "seed": seed,
        "steps": steps,
        "gradient_steps": n_grad,
        "every": every,
        "actions": list(PROBE_ACTIONS),
        "v_star": optimal_value(),
        "trace": trace,
        "seconds": time.perf_counter() - t0,
    }


#: Where ``python -m pathrl.experiments.pps_trace`` writes by default, under the results folder.
TRACE_SUBDIR = "exploration/pps_trace"


def load_trace(seed: int, folder=None) -> dict | None:
    """The committed trace of ``seed`` (:func:`trace_pps`'s result) from ``folder`` (default
    :func:`pathrl.resources.results_dir` of :data:`TRACE_SUBDIR`), or None if there is none; a
    missing default folder draws a one-line warning that says how to get it."""
    seed = check_int("seed", seed, low=0)
    if folder is None:
        folder = results_dir(TRACE_SUBDIR)
        if not folder.is_dir():
            warnings.warn(missing_results(folder, "PPS traces", "python -m pathrl.experiments.pps_trace"), stacklevel=2)
    path = Path(folder) / f"pps-trace-s{seed:02d}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def plot_trace(result: dict, path=None):
    """Three panels over gradient steps: the critic's Q(s0, a) with V*(s0), the policy's mean at
    s0, and the evaluation return with the goal reached. Saves a PNG to ``path`` if given."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    tr = result["trace"]
    steps = np.array([r["step"] for r in tr])
    q = np.array([r["q1"] for r in tr])
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for j, a in enumerate(result["actions"]):
        axes[0].plot(steps, q[:, j], label=f"Q1(s0, {a:+.1f})")
    axes[0].axhline(result["v_star"], color="k", ls="--", label=f"V*(s0) = {result['v_star']:.1f}")
    axes[0].set_ylabel("critic at s0 = (0, 0)")
    axes[0].legend(fontsize=8, ncol=3)
    axes[1].plot(steps, [np.tanh(r["policy_mean"]) for r in tr], color="C4")
    axes[1].axhline(0.0, color="0.7", lw=0.8)
    axes[1].set_ylabel("deterministic action\nat s0, tanh(mean)")
    colors = {"G1": "C1", "G2": "C2", "none": "C3"}
    ret = [r["return"] for r in tr]
    axes[2].plot(steps, ret, color="0.6", lw=0.8)
    for goal, c in colors.items():
        pick = [i for i, r in enumerate(tr) if r["goal"] == goal]
        axes[2].scatter(steps[pick], np.asarray(ret)[pick], color=c, s=18, label=f"ends at {goal}", zorder=3)
    axes[2].set_ylabel("evaluation return")
    axes[2].set_xlabel("SAC gradient steps on the LQR-RRT data")
    axes[2].legend(fontsize=8)
    fig.suptitle(f"PPS, seed {result['seed']}: the critic, the policy and the return during offline training")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=100)
    return fig


def main(argv=None) -> None:
    from pathrl.config import single_thread

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--steps", type=int, default=budget(100_000, 1000))
    ap.add_argument("--every", type=int, default=budget(2500, 100))
    ap.add_argument("--out", default=str(results_dir(TRACE_SUBDIR)), help="the folder to write the traces to")
    args = ap.parse_args(argv)
    single_thread()
    result = trace_pps(args.seed, args.steps, args.every, progress=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"pps-trace-s{args.seed:02d}"
    stem.with_suffix(".json").write_text(json.dumps(result, indent=1))
    plot_trace(result, stem.with_suffix(".png"))
    last = result["trace"][-1]
    print(f"wrote {stem}.json/.png in {result['seconds']:.0f} s; V*(s0) = {result['v_star']:.1f}, final "
          f"Q1(s0, .) = {np.round(last['q1'], 1).tolist()}, return {last['return']:.1f} ({last['goal']})")


if __name__ == "__main__":
    main()
