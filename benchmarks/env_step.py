"""Steps per second of each pathrl env against gymnasium's Pendulum-v1, measured in one run.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/env_step.py [--steps 2000] [--repeats 25]
Targets: every ratio ours / Pendulum-v1 >= 1.0 (issue 2), and >= 1.2 for UnicyclePID-v0 (issue 19,
item 5). The envs take turns in short chunks of
``steps`` random-action steps (resets included) and each keeps its fastest chunk, so background
load on a shared machine hits all envs alike and is filtered out.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import pathrl

BASELINE = "Pendulum-v1"
#: The ratio to BASELINE each env must reach (1.0 unless listed).
TARGETS = {"pathrl/UnicyclePID-v0": 1.2}


def make_stepper(env_id: str, n_steps: int, seed: int = 0):
    """A function timing ``n_steps`` steps of the raw env (as a vectorised trainer steps it)."""
    env = gym.make(env_id).unwrapped
    rng = np.random.default_rng(seed)
    scale = 2.0 if env_id == BASELINE else 1.0  # Pendulum's torque range is [-2, 2]
    env.reset(seed=seed)

    def chunk() -> float:
        actions = (scale * rng.uniform(-1, 1, size=(n_steps, *env.action_space.shape))).astype(np.float32)
        t0 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return n_steps / (time.perf_counter() - t0)

    return chunk


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2_000)
    ap.add_argument("--repeats", type=int, default=25)
    args = ap.parse_args(argv)
    ids = [BASELINE, *pathrl.envs.ENV_IDS]
    steppers = {env_id: make_stepper(env_id, args.steps) for env_id in ids}
    best = dict.fromkeys(ids, 0.0)
    for _ in range(args.repeats):
        for env_id in ids:
            best[env_id] = max(best[env_id], steppers[env_id]())
    print(f"steps/s, fastest of {args.repeats} interleaved chunks of {args.steps} steps (raw envs)")
    print(f"| env | steps/s | ratio to {BASELINE} | target | met |")
    print("| --- | ---: | ---: | ---: | :---: |")
    print(f"| {BASELINE} | {best[BASELINE]:,.0f} | 1.00 | | |")
    missed = []
    for env_id in ids[1:]:
        ratio, target = best[env_id] / best[BASELINE], TARGETS.get(env_id, 1.0)
        missed += [env_id] if ratio < target else []
        print(f"| {env_id} | {best[env_id]:,.0f} | {ratio:.2f} | >= {target:.1f} | {'yes' if ratio >= target else 'NO'} |")
    print("all targets met" if not missed else f"targets NOT met: {', '.join(missed)}")


if __name__ == "__main__":
    main()
