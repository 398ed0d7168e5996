"""Seconds to grow the 1e5-transition LQR-RRT and milliseconds per steering QP, from one run.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/rrt.py [--steps 100000] [--pairs 300] [--seed 0]

Targets (issues 3 and 19): the whole RRT in <= 30 s with the cvxpy DPP steering and <= 5 s with
the condensed one, on one core. The cvxpy steering re-solves cvxpy's canonical form of the DPP
problem with Clarabel directly (``CvxpySteering.solve``); its per-QP row beside
``problem.solve()`` (``CvxpySteering.solve_reference``) shows what that saves. "On one core" is judged by the process's CPU seconds
(``time.process_time``, single-threaded), which is what a dedicated core would take; the wall
seconds are printed beside them and grow with the machine's load (printed too). The per-QP times
are interleaved over the same random (node, target) pairs and the best of ``--repeats`` is kept,
so background load affects all forms alike.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from pathrl.analysis.coverage import coverage
from pathrl.envs.double_integrator import DEFAULT_LIMITS
from pathrl.planning.rrt import grow_lqr_rrt
from pathrl.planning.steering import CondensedSteering, CvxpySteering


def _has_daqp() -> bool:
    try:
        import daqp  # noqa: F401
    except ImportError:
        return False
    return True


def qp_times(n_pairs: int, repeats: int, horizon: int, seed: int) -> dict[str, float]:
    """Best-of-``repeats`` milliseconds per solve of each steering form over the same pairs."""
    rng = np.random.default_rng(seed)
    lo, hi = DEFAULT_LIMITS.state_low, DEFAULT_LIMITS.state_high
    pairs = [(rng.uniform(lo, hi), rng.uniform(lo, hi)) for _ in range(n_pairs)]
    cvx = CvxpySteering(horizon=horizon)
    forms = {
        "cvxpy, rebuilt every solve": (cvx.solve_rebuilt, max(20, n_pairs // 10)),
        "cvxpy, DPP through problem.solve()": (cvx.solve_reference, n_pairs),
        "cvxpy, DPP (canonical QP re-solved by Clarabel)": (cvx.solve, n_pairs),
        "condensed, OSQP direct": (CondensedSteering(horizon=horizon).solve, n_pairs),
    }
    if _has_daqp():
        forms["condensed, DAQP direct"] = (CondensedSteering(horizon=horizon, solver="daqp").solve, n_pairs)
    best = dict.fromkeys(forms, np.inf)
    for _ in range(repeats):
        for name, (solve, n) in forms.items():
            t0 = time.perf_counter()
            for x0, t in pairs[:n]:
                solve(x0, t)
            best[name] = min(best[name], (time.perf_counter() - t0) / n * 1e3)
    return best


def rrt_time(steps: int, seed: int, **kwargs) -> tuple[float, float, float]:
    """(CPU seconds, wall seconds, coverage %) of one LQR-RRT run."""
    c0, t0 = time.process_time(), time.perf_counter()
    ds = grow_lqr_rrt(steps, seed=seed, **kwargs)
    return time.process_time() - c0, time.perf_counter() - t0, coverage(ds.next_states)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--pairs", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--horizon", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, load average {os.getloadavg()[0]:.2f}")

    ms = qp_times(args.pairs, args.repeats, args.horizon, args.seed)
    base = ms["cvxpy, rebuilt every solve"]
    print(f"\nms per steering QP (H = {args.horizon}), best of {args.repeats} over {args.pairs} pairs")
    print("| form | ms / QP | speed-up over rebuilt | over problem.solve() |")
    print("| --- | ---: | ---: | ---: |")
    dpp = ms["cvxpy, DPP through problem.solve()"]
    for name, t in ms.items():
        print(f"| {name} | {t:.3f} | {base / t:.1f}x | {dpp / t:.1f}x |")

    runs = {"cvxpy DPP": (dict(steering="cvxpy"), 30.0), "condensed (OSQP)": (dict(steering="condensed"), 5.0)}
    if _has_daqp():
        runs["condensed (DAQP)"] = (dict(steering="condensed", solver="daqp"), 5.0)
    print(f"\nLQR-RRT, {args.steps} transitions, seed {args.seed}, horizon {args.horizon}, batch 8 (default)")
    print("| steering | CPU seconds | wall seconds | target (CPU) | met | coverage % |")
    print("| --- | ---: | ---: | ---: | :---: | ---: |")
    secs = {}
    for name, (kw, target) in runs.items():
        secs[name], wall, cov = rrt_time(args.steps, args.seed, horizon=args.horizon, **kw)
        met = "yes" if secs[name] <= target else "NO"
        print(f"| {name} | {secs[name]:.2f} | {wall:.2f} | <= {target:.0f} | {met} | {cov:.2f} |", flush=True)
    for name in list(secs)[1:]:
        print(f"ratio of CPU seconds, cvxpy DPP / {name}: {secs['cvxpy DPP'] / secs[name]:.1f}x")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    if args.steps != 100_000:
        print("(the targets are for 100000 transitions; this run used a different budget)")


if __name__ == "__main__":
    main()
