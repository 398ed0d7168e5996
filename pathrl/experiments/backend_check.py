"""Does the backend change the science? The PPS paper's runs on sbx (JAX) against the committed
ones on SB3 (torch), method by method (issue 15).

Run the candidate runs, then the comparison (the table goes to ``results/exploration/backends.md``)::

    python -m pathrl.experiments.backend_check --run       # 3 seeds of PPO, DDPG, SAC, PPS on sbx
    python -m pathrl.experiments.backend_check             # compare and write the table

For each method (no exploring starts) the table gives, over the reference (SB3) runs and the
candidate (sbx) runs: where each run ends (G2, G1 or neither, :func:`~pathrl.analysis.evaluation.run_outcome`),
its coverage (Table 2) and its score (Figure 3). A candidate run is *within the seed spread*
when its value lies in the [min, max] of the reference runs. The same seed number on two backends
is not the same run (other network initialisations and random streams), so outcomes are compared
as distributions, with the same seeds shown beside each other only for reading.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pathrl.experiments.exploration import job_name, method_label
from pathrl.experiments.runner import load_result

#: The methods compared: the paper's four without exploring starts.
METHODS = [("ppo", False), ("ddpg", False), ("sac", False), ("pps", False)]
REFERENCE = Path("results/exploration")
CANDIDATE = Path("results/exploration/backend-sbx")
OUT = Path("results/exploration/backends.md")


def run_candidates(seeds: int = 3, out=CANDIDATE, backend: str = "sbx", jobs: int = 1, progress: bool = True) -> dict:
    """The candidate runs: :func:`~pathrl.experiments.exploration.reproduce` of :data:`METHODS` on
    ``backend`` into ``out`` (resumable, as every reproduction)."""
    from pathrl.experiments.exploration import reproduce

    return reproduce(seeds=seeds, methods=METHODS, backend=backend, jobs=jobs, out=out, progress=progress,
                     sb2_settings=False)


def _runs(folder: Path, algo: str, es: bool, max_seed: int = 100) -> list[dict]:
    runs = []
    for seed in range(max_seed):
        r = load_result(folder, job_name(algo, es, seed))
        if r is not None:
            runs.append(r)
    return runs


def compare(reference=REFERENCE, candidate=CANDIDATE) -> list[dict]:
    """One row per method of :data:`METHODS` with runs in both folders (module docstring)."""
    from pathrl.analysis.evaluation import run_outcome

    rows = []
    for algo, es in METHODS:
        ref, cand = _runs(Path(reference), algo, es), _runs(Path(candidate), algo, es)
        if not ref or not cand:
            continue
        row = {"method": method_label(algo, es), "algo": algo,
               "reference_backend": "/".join(sorted({r.get("backend", "sb3") for r in ref})),
               "candidate_backend": "/".join(sorted({r.get("backend", "sb3") for r in cand})),
               "reference_runs": len(ref), "candidate_runs": len(cand)}
        for key in ("coverage", "score"):
            lo, hi = min(r[key] for r in ref), max(r[key] for r in ref)
            vals = [float(r[key]) for r in cand]
            row[f"{key}_reference_range"] = (float(lo), float(hi))
            row[f"{key}_candidate"] = vals
            row[f"{key}_within"] = sum(lo <= v <= hi for v in vals)
        ref_out = [run_outcome(r) for r in ref]
        row["ends_reference"] = {g: ref_out.count(g) for g in ("G2", "G1", "neither") if g in ref_out}
        row["ends_candidate"] = [f"s{r['seed']}: {run_outcome(r)}" for r in cand]
        paired = {r["seed"]: run_outcome(r) for r in ref}
        row["ends_reference_same_seeds"] = [f"s{r['seed']}: {paired.get(r['seed'], '-')}" for r in cand]
        row["candidate_outcomes_seen_in_reference"] = sum(run_outcome(r) in ref_out for r in cand)
        row["candidate_seconds_per_step"] = sum(r["seconds_per_step"] for r in cand) / len(cand)
        row["reference_seconds_per_step"] = sum(r["seconds_per_step"] for r in ref) / len(ref)
        rows.append(row)
    return rows


def markdown(rows: list[dict], reference=REFERENCE, candidate=CANDIDATE) -> str:
    lines = [
        f"# Does the backend change the science? `{candidate}` against `{reference}`",
        "",
        "Made by `python -m pathrl.experiments.backend_check` (the candidate runs by `... --run`: "
        "`reproduce(seeds=3, methods=<PPO, DDPG, SAC, PPS>, backend='sbx')`). Same settings (the sb2 preset), "
        "no exploring starts. A candidate value is *within* when it lies in the [min, max] of the reference "
        "runs. Ends at: G2 when at least half of a run's 10 evaluation episodes end there, else G1 "
        "(at least half there), else neither. The same seed number is not the same run on two backends.",
        "",
        "| method | backends (ref / cand) | runs | ends at: reference | ends at: candidate | same seeds, reference "
        "| coverage %: reference [min, max] | candidate | within | score: reference [min, max] | candidate "
        "| within | ms per env step (ref / cand) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ends_ref = ", ".join(f"{g} {n}" for g, n in r["ends_reference"].items())
        cl, ch = r["coverage_reference_range"]
        sl, sh = r["score_reference_range"]
        lines.append(
            f"| {r['method']} | {r['reference_backend']} / {r['candidate_backend']} "
            f"| {r['reference_runs']} / {r['candidate_runs']} | {ends_ref} | {'; '.join(r['ends_candidate'])} "
            f"| {'; '.join(r['ends_reference_same_seeds'])} | [{cl:.1f}, {ch:.1f}] "
            f"| {', '.join(f'{v:.1f}' for v in r['coverage_candidate'])} | {r['coverage_within']}/{r['candidate_runs']} "
            f"| [{sl:.1f}, {sh:.1f}] | {', '.join(f'{v:.1f}' for v in r['score_candidate'])} "
            f"| {r['score_within']}/{r['candidate_runs']} "
            f"| {1e3 * r['reference_seconds_per_step']:.2f} / {1e3 * r['candidate_seconds_per_step']:.2f} |"
        )
    all_in = all(r["coverage_within"] == r["score_within"] == r["candidate_runs"]
                 == r["candidate_outcomes_seen_in_reference"] for r in rows)
    lines += ["", "Every candidate run within the reference's seed spread on coverage and score, and ending at a "
              f"goal the reference runs also end at: **{'yes' if all_in and rows else 'no'}**."]
    if len(rows) < len(METHODS):
        lines.append(f"Only {len(rows)} of the {len(METHODS)} methods have runs in both folders so far.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="store_true", help="run (or resume) the candidate runs first")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--reference", default=str(REFERENCE))
    ap.add_argument("--candidate", default=str(CANDIDATE))
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    if args.run:
        run_candidates(args.seeds, args.candidate)
    text = markdown(compare(args.reference, args.candidate), args.reference, args.candidate)
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
