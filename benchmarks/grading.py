"""Seconds to grade one notebook with the default time limits, per solution, exercise and hostile
submission, as a markdown table.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/grading.py [--no-hostile]

Target (issue 7): grading one notebook takes <= 60 s on 2 cores, including hostile notebooks that
loop forever (which use up their cell and question time limits) or kill their kernel (restarts).
The ratio column is the measured time over the 60 s target (<= 1 passes).
"""

from __future__ import annotations

import argparse
import copy
import tempfile
import time
from pathlib import Path

import nbformat

from pathrl.grading import markers
from pathrl.grading.grader import BUDGET, CELL_TIMEOUT, CHECK_TIMEOUT, grade_notebook

ROOT = Path(__file__).resolve().parents[1]
TARGET = 60.0


def _hostile(folder: Path) -> list[tuple[str, Path]]:
    """Two worst cases built from the PPO/DDPG solution: a spinning function and cell, a killed kernel."""
    base = nbformat.read(ROOT / "solutions" / "03_ppo_ddpg.ipynb", as_version=4)
    answers = {markers.question_meta(c)["question"]: i for i, c in enumerate(base.cells) if markers.question_meta(c)}

    def inject(nb, qid, code):
        c = nb.cells[answers[qid]]
        c.source = c.source.replace("    # BEGIN SOLUTION\n", "".join(f"    {s}\n" for s in code) + "    # BEGIN SOLUTION\n")

    loop = copy.deepcopy(base)
    inject(loop, "q1", ["import signal", "signal.signal(signal.SIGALRM, signal.SIG_IGN)", "while True:", "    pass"])
    loop.cells.append(nbformat.v4.new_code_cell("while True:\n    pass"))
    kill = copy.deepcopy(base)
    inject(kill, "q2", ["import os", "os._exit(3)"])
    kill.cells.insert(2, nbformat.v4.new_code_cell("import os, signal\nos.kill(os.getpid(), signal.SIGKILL)"))
    out = []
    for name, nb in (("loops forever", loop), ("kills its kernel", kill)):
        d = folder / name.replace(" ", "_")
        d.mkdir()
        nbformat.write(nb, d / "03_ppo_ddpg.ipynb")
        out.append((f"hostile: {name}", d / "03_ppo_ddpg.ipynb"))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-hostile", action="store_true", help="only the solutions and the exercises")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [(f"solution {p.stem}", p) for p in sorted((ROOT / "solutions").glob("*.ipynb"))]
        jobs += [(f"exercise {p.stem}", p) for p in sorted((ROOT / "exercises").glob("*.ipynb"))]
        if not args.no_hostile:
            jobs += _hostile(Path(tmp))
        print(f"limits: {CELL_TIMEOUT:g} s per cell, {CHECK_TIMEOUT:g} s per question, {BUDGET:g} s per notebook\n")
        print("| notebook | score | seconds | seconds / 60 s target |")
        print("| --- | --- | --- | --- |")
        worst = 0.0
        for name, path in jobs:
            t0 = time.perf_counter()
            r = grade_notebook(path)
            secs = time.perf_counter() - t0
            worst = max(worst, secs)
            print(f"| {name} | {r.score:.3g} / {r.max_score:g} | {secs:.1f} | {secs / TARGET:.2f} |", flush=True)
    print(f"\nslowest: {worst:.1f} s = {worst / TARGET:.2f} of the target ({'pass' if worst <= TARGET else 'FAIL'})")


if __name__ == "__main__":
    main()
