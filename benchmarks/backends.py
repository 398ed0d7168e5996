"""SB3 (torch) against sbx (JAX) and the fused loop (:mod:`pathrl.rl.fused`), interleaved in one
run: time per env step of SAC, DDPG and PPO at the PPS paper's settings (the "sb2" preset,
:mod:`pathrl.rl.agents`), and PPS's offline gradient steps per second on a full replay buffer
(:func:`pathrl.rl.pps.train_offline`; SB3 and sbx: PPS has no fused form).

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/backends.py [--rounds 3] [--steps 3000] [--grad 6000]

Each round times every (algorithm, backend) once, the two backends back to back and in alternating
order, so both see the same machine load; the table gives each round's figures and the ratios
of their medians. Both run on one thread (torch: ``set_num_threads(1)``; JAX: XLA's one-thread
flags, :func:`pathrl.rl.backends.jax_single_thread`). JAX's compilation is left out: each model
first runs a warm-up (``learning_starts`` + 300 env steps, or one offline call) that compiles it;
a fused run's first chunk of 1000 steps compiles it and is not timed.

Targets (issue 15): SAC at least 3x faster per env step on sbx, PPS's offline steps at least 4x.

``--path-following [--epochs 4]`` times instead what an exit-trap job of the path-following ablations
costs (:mod:`pathrl.experiments.path_following_ablations`): PPO and DDPG at the "spinning_up" preset
with the paper's networks on UnicyclePath, epochs of 4000 env steps on the line, SB3 against the
fused backend, interleaved per round; CPU seconds of training per run, the fused compilation
included (a run pays it), the per-epoch evaluations left out.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pathrl.config import single_thread
from pathrl.rl.backends import installed, jax_single_thread

TARGETS = {"sac": 3.0, "pps": 4.0}


def env_step_ms(algo: str, backend: str, steps: int, seed: int) -> float:
    """ms per env step of ``algo`` (sb2 preset) on the double integrator, after a warm-up."""
    from pathrl.envs.double_integrator import DoubleIntegratorEnv
    from pathrl.rl.agents import make_agent

    model = make_agent(algo, DoubleIntegratorEnv(), preset="sb2", seed=seed, backend=backend)
    warm = 400 if algo != "ppo" else 384  # past SAC's learning_starts and a DDPG/PPO update or three
    model.learn(warm)
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return 1e3 * (time.perf_counter() - t0) / steps


def fused_env_step_ms(algo: str, steps: int, seed: int) -> float:
    """ms per env step of ``algo`` (sb2 preset) on the fused loop, past its first 1000-step chunk
    (compilation included there), with Figure 3's evaluations every 10 episodes."""
    from pathrl.rl import fused
    from pathrl.rl.fused.loop import train

    total = steps + 1000
    t0 = time.perf_counter()
    out = train(fused.make(algo), seed, total, eval_episodes=range(10, total // 100 + 1, 10))
    return 1e3 * (time.perf_counter() - t0 - out["compile_seconds"]) / steps


def offline_steps_per_second(backend: str, dataset, grad: int, seed: int) -> float:
    """PPS's offline SAC gradient steps per second on the full buffer, as run_pps makes them
    (train_offline's default chunks: 1000 a call on SB3, 10 000 on sbx), after one warm-up call."""
    from pathrl.rl.pps import SBX_CHUNK, fill_replay_buffer, make_pps_agent, train_offline

    model = make_pps_agent(len(dataset), seed=seed, backend=backend)
    fill_replay_buffer(model, dataset)
    chunk = SBX_CHUNK if backend == "sbx" else 1000
    grad = max(chunk, grad // chunk * chunk)
    train_offline(model, chunk)  # compiles sbx's loop for this call size
    t0 = time.perf_counter()
    train_offline(model, grad)
    return grad / (time.perf_counter() - t0)


def path_following_cpu(algo: str, backend: str, epochs: int, seed: int) -> float:
    """CPU seconds of training of one exit-trap-like run (:func:`pathrl.experiments.path_following.train_run`
    at the spinning_up preset, ``epochs`` epochs of 4000 steps on the line, one evaluation episode
    per epoch and none after), its compilation included."""
    from pathrl.experiments.path_following import train_run

    r = train_run(algo, "path", True, seed=seed, steps_per_epoch=4000, epochs=epochs, warmup_epochs=epochs,
                  n_eval_random=0, n_eval_star=0, n_epoch_eval=1, epoch_eval_steps=100, preset="spinning_up",
                  net="paper", warmup_path="line_edge", backend=backend,
                  env_kwargs=dict(lookahead=0.3, on_leave="terminate", gamma=0.99), agent_kwargs=dict(gamma=0.99))
    return float(r["train_cpu_seconds"])


def path_following_main(rounds: int, epochs: int) -> None:
    rows: dict[tuple[str, str], list[float]] = {}
    t_start = time.perf_counter()
    print(f"path-following jobs: spinning_up preset, paper nets, UnicyclePath, {epochs} epochs of 4000 steps; "
          f"{rounds} rounds; CPU seconds of training per run (fused: compilation included)")
    for r in range(rounds):
        for algo in ("ppo", "ddpg"):
            for backend in (("sb3", "fused"), ("fused", "sb3"))[r % 2]:
                value = path_following_cpu(algo, backend, epochs, r)
                rows.setdefault((algo, backend), []).append(value)
                print(f"  round {r + 1}: {algo:4s} {backend}: {value:8.1f} CPU-s", flush=True)
    print(f"\n(measured in {time.perf_counter() - t_start:.0f} s)\n")
    print("| algorithm | SB3 CPU-s per run, per round | fused CPU-s per run, per round | fused speed-up (medians) |")
    print("|---|---|---|---|")
    for algo in ("ppo", "ddpg"):
        a, f = rows[(algo, "sb3")], rows[(algo, "fused")]
        print(f"| {algo.upper()} | {', '.join(f'{v:.1f}' for v in a)} | {', '.join(f'{v:.1f}' for v in f)} "
              f"| {np.median(a) / np.median(f):.1f}x |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=3000, help="timed env steps per online run")
    ap.add_argument("--grad", type=int, default=6000, help="timed offline gradient steps per PPS run (SB3)")
    ap.add_argument("--transitions", type=int, default=20_000, help="RRT transitions in PPS's buffer")
    ap.add_argument("--path-following", action="store_true",
                    help="time the path-following ablations' jobs (SB3 against fused) instead")
    ap.add_argument("--epochs", type=int, default=4, help="--path-following: epochs of 4000 steps per run")
    args = ap.parse_args(argv)
    if args.path_following:
        if args.rounds < 1 or args.epochs < 1:
            raise SystemExit("benchmarks/backends.py: --rounds and --epochs must be >= 1")
        jax_single_thread()
        single_thread()
        return path_following_main(args.rounds, args.epochs)
    if not installed("sbx"):
        raise SystemExit("benchmarks/backends.py: sbx is not installed (pip install -e '.[fast]')")
    jax_single_thread()
    single_thread()
    import jax
    import sbx
    import stable_baselines3
    import torch

    from pathrl.planning.rrt import grow_lqr_rrt

    print(f"SB3 {stable_baselines3.__version__} (torch {torch.__version__}, {torch.get_num_threads()} thread) "
          f"against sbx {sbx.__version__} (jax {jax.__version__}, XLA one thread); sb2 preset, DoubleIntegrator-v0; "
          f"{args.rounds} rounds, {args.steps} env steps per online run, {args.transitions} RRT transitions for PPS")
    dataset = grow_lqr_rrt(args.transitions, seed=0)
    rows: dict[tuple[str, str], list[float]] = {}
    t_start = time.perf_counter()
    for r in range(args.rounds):
        order = [("sb3", "sbx", "fused"), ("sbx", "fused", "sb3"), ("fused", "sb3", "sbx")][r % 3]
        for algo in ("sac", "ddpg", "ppo", "pps"):
            for backend in order:
                if algo == "pps":
                    if backend == "fused":
                        continue
                    # sbx gets 5x SB3's steps so that its timed part is as long as SB3's
                    value = offline_steps_per_second(backend, dataset, args.grad * (5 if backend == "sbx" else 1), r)
                elif backend == "fused":
                    value = fused_env_step_ms(algo, 10 * args.steps, r)  # 10x the steps: a timed part as long
                else:
                    value = env_step_ms(algo, backend, args.steps, r)
                rows.setdefault((algo, backend), []).append(value)
                unit = "gradient steps/s" if algo == "pps" else "ms per env step"
                print(f"  round {r + 1}: {algo:4s} {backend}: {value:8.2f} {unit}", flush=True)
    print(f"\n(measured in {time.perf_counter() - t_start:.0f} s)\n")
    print("| what | SB3 (torch), per round | sbx (JAX), per round | fused, per round | sbx speed-up | fused speed-up "
          "| target (fastest) |")
    print("|---|---|---|---|---|---|---|")
    for algo in ("sac", "ddpg", "ppo", "pps"):
        a, b, f = rows[(algo, "sb3")], rows[(algo, "sbx")], rows.get((algo, "fused"))
        if algo == "pps":
            what, ratio, ratio_f = "PPS offline gradient steps per second", np.median(b) / np.median(a), None
        else:
            what = f"{algo.upper()} ms per env step"
            ratio, ratio_f = np.median(a) / np.median(b), np.median(a) / np.median(f)
        best = max(ratio, ratio_f or 0.0)
        target = TARGETS.get(algo)
        verdict = "-" if target is None else f">= {target:g}x: {'met' if best >= target else '**missed**'}"
        fused_cells = ("-", "-") if f is None else (", ".join(f"{v:.3f}" for v in f), f"{ratio_f:.1f}x")
        print(f"| {what} | {', '.join(f'{v:.2f}' for v in a)} | {', '.join(f'{v:.2f}' for v in b)} "
              f"| {fused_cells[0]} | {ratio:.2f}x | {fused_cells[1]} | {verdict} |")


if __name__ == "__main__":
    main()
