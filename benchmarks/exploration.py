"""Time per env step of SAC at the PPS paper's settings (Stable Baselines 2: [64, 64], batch 64)
against SB3's defaults ([256, 256], batch 256), measured in this run; and the wall time of the
full reproduction, read from its results folder.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/exploration.py [--steps 2000] [--repeats 3]
     [--results results/exploration]

Target (issue 4): the paper's settings are >= 2x faster per step than SB3's defaults, as smaller
networks on one thread should be. The two settings are timed interleaved, ``repeats`` times
each, after their random warm-up (learning_starts), and the best time is kept, so background
load on a shared machine hits both alike.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pathrl.config import budget, single_thread
from pathrl.envs.double_integrator import DoubleIntegratorEnv
from pathrl.rl.agents import make_agent


def seconds_per_step(preset: str, steps: int, seed: int = 0) -> float:
    """Seconds per env step of SAC learning, each step with its one gradient step."""
    model = make_agent("sac", DoubleIntegratorEnv(), preset=preset, seed=seed)
    model.learn(model.learning_starts + 50)  # warm-up: random actions, first updates, allocations
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return (time.perf_counter() - t0) / steps


def reproduction_time(results: Path) -> str:
    """The full reproduction's wall time, from ``sessions.json`` and the jobs' ``wall_seconds``."""
    try:
        summary = json.loads((results / "summary.json").read_text())
    except (OSError, ValueError):
        return f"no reproduction found in {results} (run `pathrl reproduce exploration` first)"
    sessions = summary.get("sessions", [])
    jobs = [json.loads(p.read_text()) for p in results.glob("*-s[0-9][0-9].json")]
    per_method: dict[str, list[float]] = {}
    for j in jobs:
        key = j["algo"] + ("-es" if j["exploring_starts"] else "")
        per_method.setdefault(key, []).append(j["wall_seconds"])
    lines = [
        f"full reproduction in {results}: {summary['finished_jobs']}/{summary['total_jobs']} jobs, "
        f"{summary['seeds']} seeds x {summary['steps']} steps",
        f"  wall time: {summary.get('busy_wall_seconds', 0.0) / 3600:.2f} h with jobs running "
        f"({sum(s['wall_seconds'] for s in sessions) / 3600:.2f} h in {len(sessions)} completed session(s)); "
        f"job time: {sum(j['wall_seconds'] for j in jobs) / 3600:.2f} CPU-h",
    ]
    for key, secs in sorted(per_method.items()):
        lines.append(f"  {key:8s} {len(secs):2d} runs, {sum(secs) / len(secs) / 60:6.1f} min per run")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=budget(2000, 200))
    p.add_argument("--repeats", type=int, default=budget(3, 1))
    p.add_argument("--results", default="results/exploration")
    args = p.parse_args()
    single_thread()
    best = {"sb2": float("inf"), "sb3": float("inf")}
    for _ in range(args.repeats):
        for preset in best:
            best[preset] = min(best[preset], seconds_per_step(preset, args.steps))
    print(f"SAC, {args.steps} steps, best of {args.repeats}, 1 torch thread:")
    print(f"  paper (sb2: [64, 64], batch 64):   {best['sb2'] * 1e3:6.2f} ms/step")
    print(f"  SB3 defaults ([256, 256], batch 256): {best['sb3'] * 1e3:6.2f} ms/step")
    ratio = best["sb3"] / best["sb2"]
    print(
        f"  speed-up of the paper's settings: {ratio:.2f}x (target >= 2x: {'met' if ratio >= 2 else 'NOT met'})"
    )
    print(reproduction_time(Path(args.results)))


if __name__ == "__main__":
    main()
