"""Measured costs of the path-following experiments, and the search behind the fixed PID gains.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/path_following.py            # speeds
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/path_following.py --tune-pid # the gain search
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/path_following.py --ppo-variants  # ~6 CPU-min

Speeds: env steps per second of both envs under the classical trackers, and milliseconds per
training step of SB3 PPO and DDPG with the ``path_following`` preset, all from the same run, so
the ratios printed (DDPG / PPO) hold for this machine's load at the time. These numbers set the
full budget in :func:`pathrl.experiments.path_following.settings`.

PPO variants: PPO on the fixed line only (8e4 steps, epochs of 2000, seed 0) with the preset and
with single settings changed, to see whether SB3's defaults are what keeps PPO from the line.

The PID search: every gain triple of a small grid on 20 random polylines of seeds 1000-1019
(disjoint from the evaluation seeds), ranked by completion rate, then mean cross-track error.
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from pathrl.config import single_thread


def _env(key: str, path="random", **kw):
    from pathrl.experiments.path_following import ENV_KWARGS, _make_env

    return _make_env(key, path, dict(ENV_KWARGS, **kw))


def tracker_speed(n_episodes: int = 10) -> dict:
    from pathrl.analysis.path_metrics import evaluate
    from pathrl.control.pid import FixedGains
    from pathrl.control.pursuit import PurePursuit

    out = {}
    for key, make in (("path", PurePursuit.from_env), ("pid", FixedGains.from_env)):
        env = _env(key).unwrapped
        t0 = time.perf_counter()
        eps = evaluate(make(env), env, range(n_episodes))
        n = sum(ep["length"] for ep in eps)
        out[key] = 1e3 * (time.perf_counter() - t0) / n
    return out


def training_speed(steps: int = 3000) -> dict:
    from pathrl.rl.agents import make_agent

    out = {}
    for algo in ("ppo", "ddpg"):
        for key in ("path", "pid"):
            model = make_agent(algo, _env(key), preset="path_following", seed=0)
            t0 = time.perf_counter()
            model.learn(steps)
            out[(algo, key)] = 1e3 * (time.perf_counter() - t0) / steps
    return out


def tune_pid(seeds=range(1000, 1020)) -> list[tuple]:
    from pathrl.analysis.path_metrics import evaluate, summarize
    from pathrl.control.pid import FixedGains

    env = _env("pid").unwrapped
    rows = []
    for gains in itertools.product((0.5, 1.0, 2.0, 3.0, 5.0), (0.0, 0.2), (0.0, 0.1, 0.3)):
        m = summarize(evaluate(FixedGains.from_env(env, gains), env, seeds))
        rows.append((m["completion_rate"], -m["mean_cte"], gains, m))
    rows.sort(key=lambda r: (r[0], r[1]), reverse=True)
    for rate, neg_cte, gains, m in rows:
        print(f"K={gains}: completion rate {rate:.2f}, mean CTE {-neg_cte:.4f}, max CTE {m['max_cte']:.3f}")
    return rows


PPO_VARIANTS = {
    "preset (SB3 defaults)": {},
    "log_std_init=-0.5 (Spinning Up's initial std)": {"policy_kwargs": {"log_std_init": -0.5}},
    "no gradient clipping (as Spinning Up)": {"max_grad_norm": 1e6},
    "Spinning Up-like update": {
        "n_steps": 4000,
        "batch_size": 4000,
        "n_epochs": 80,
        "target_kl": 0.01,
        "gae_lambda": 0.97,
        "max_grad_norm": 1e6,
        "policy_kwargs": {"log_std_init": -0.5},
    },
    "gamma=0.95": {"gamma": 0.95},
}


def ppo_variants(steps_per_epoch: int = 2000, epochs: int = 40) -> None:
    from pathrl.experiments.path_following import train_run

    for name, kwargs in PPO_VARIANTS.items():
        r = train_run(
            "ppo",
            "path",
            True,
            0,
            steps_per_epoch,
            epochs,
            warmup_epochs=epochs,
            n_eval_random=10,
            n_eval_star=5,
            n_epoch_eval=2,
            agent_kwargs=kwargs,
        )
        train = np.round(r["epoch_reward_per_step"][-5:].mean(), 2)
        det = np.round(r["epoch_det_reward_per_step"][-5:].mean(), 2)
        comp = np.round(r["epoch_det_completion"][-5:].mean(), 2)
        out = np.round(r["epoch_det_left_field"][-5:].mean(), 2)
        print(
            f"{name}: last 5 epochs on the line: train {train}, deterministic {det} per step, "
            f"completion {comp}, left the field {out}; random polylines afterwards: "
            f"completion rate {r['metrics_random']['completion_rate']:.2f}"
        )


def main() -> None:
    single_thread()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tune-pid", action="store_true")
    p.add_argument("--ppo-variants", action="store_true")
    p.add_argument("--steps", type=int, default=3000, help="training steps per speed measurement")
    args = p.parse_args()
    if args.tune_pid:
        tune_pid()
        return
    if args.ppo_variants:
        ppo_variants()
        return
    tr = tracker_speed()
    print(f"env + tracker: UnicyclePath {tr['path']:.3f} ms/step, UnicyclePID {tr['pid']:.3f} ms/step")
    sp = training_speed(args.steps)
    for (algo, key), ms in sp.items():
        print(f"{algo.upper():4s} on {key:4s}: {ms:.2f} ms per training step")
    for key in ("path", "pid"):
        print(f"DDPG / PPO on {key}: {sp[('ddpg', key)] / sp[('ppo', key)]:.1f}x")
    print(f"(mean of both envs: PPO {np.mean([sp[('ppo', k)] for k in ('path', 'pid')]):.2f} ms/step)")


if __name__ == "__main__":
    main()
