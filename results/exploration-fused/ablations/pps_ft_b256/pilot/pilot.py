"""One run of the pilot that chose ``pps_ft_b256``'s batch (README.md beside this file): online SAC + ES
at the paper's settings, bootstrapped through a time-limit end, on the fused backend.

Usage: ``OMP_NUM_THREADS=1 python pilot.py SETTING SEED STEPS``, SETTING one of base, b256, te3, lr1e4;
prints one JSON line (the lines of ``pilot.jsonl``).
"""

import json
import sys
import time

from pathrl.experiments.exploration import run_online

SETTINGS = {"base": None, "b256": {"batch_size": 256}, "te3": {"target_entropy": -3.0},
            "lr1e4": {"learning_rate": 1e-4}}

if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] not in SETTINGS:
        sys.exit(f"usage: pilot.py SETTING SEED STEPS, SETTING one of {sorted(SETTINGS)}")
    name, seed, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    t = time.time()
    r = run_online("sac", True, seed, steps, backend="fused", timeout_as_terminal=False, overrides=SETTINGS[name])
    print(json.dumps({"v": name, "seed": seed, "steps": steps, "score": round(r["score"], 2), "n_g2": r["n_g2"],
                      "evals": [round(e["return"], 1) for e in r["evaluations"]], "s": round(time.time() - t)}))
