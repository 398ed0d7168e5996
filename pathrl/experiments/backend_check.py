"""Does the backend change the science? The PPS paper's runs on a faster backend against the
committed ones, method by method (issue 15). Two checks (:data:`CHECKS`):

- ``sbx``: PPO, DDPG, SAC and PPS on sbx (JAX) against the first reproduction on SB3 (torch),
  3 seeds, at its configuration (``sb2_settings=False``);
- ``fused``: PPO, DDPG and SAC on the fused loop (:mod:`pathrl.rl.fused`) against the paper
  configuration's rerun (SAC on sbx, DDPG and PPO on SB3), 5 seeds. PPS is left out: its offline
  training is sbx's in both;
- ``fused_round1``: the same three against the first reproduction, all on SB3, 11 seeds a side:
  the widest reference there is.

Run a check's candidate runs, then the comparison (every check with runs goes into one table file,
``results/exploration/backends.md``)::

    python -m pathrl.experiments.backend_check --run fused   # or --run sbx (resumable)
    python -m pathrl.experiments.backend_check               # compare and write the tables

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

#: The checks: each a reference folder of committed runs, the candidate backend and its folder,
#: the configuration (``sb2_settings`` of :func:`~pathrl.experiments.exploration.make_jobs`), the
#: methods and the seeds.
CHECKS = {
    "sbx": dict(backend="sbx", reference=REFERENCE, candidate=CANDIDATE, sb2_settings=False, methods=METHODS,
                seeds=3),
    "fused": dict(backend="fused", reference=Path("results/exploration-r2"),
                  candidate=Path("results/exploration-r2/backend-fused"), sb2_settings=True, methods=METHODS[:3],
                  seeds=5),
    "fused_round1": dict(backend="fused", reference=REFERENCE, candidate=Path("results/exploration/backend-fused"),
                         sb2_settings=False, methods=METHODS[:3], seeds=11),
}


def run_candidates(check: str = "sbx", jobs: int = 1, progress: bool = True) -> dict:
    """The candidate runs of ``check`` (a key of :data:`CHECKS`):
    :func:`~pathrl.experiments.exploration.reproduce` of its methods on its backend into its
    candidate folder (resumable, as every reproduction)."""
    from pathrl.experiments.exploration import reproduce

    if check not in CHECKS:
        raise ValueError(f"check must be one of {sorted(CHECKS)}, got {check!r}")
    c = CHECKS[check]
    return reproduce(seeds=c["seeds"], methods=c["methods"], backend=c["backend"], jobs=jobs, out=c["candidate"],
                     progress=progress, sb2_settings=c["sb2_settings"])


def _runs(folder: Path, algo: str, es: bool, max_seed: int = 100) -> list[dict]:
    runs = []
    for seed in range(max_seed):
        r = load_result(folder, job_name(algo, es, seed))
        if r is not None:
            runs.append(r)
    return runs


def compare(reference=REFERENCE, candidate=CANDIDATE) -> list[dict]:
    """One row per method of :data:`METHODS` with runs in both folders (module docstring)."""
    from pathrl.analysis.evaluation import median_difference_interval, run_outcome
    from pathrl.analysis.path_metrics import difference_interval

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
        # the distributions: candidate minus reference, mean coverage and median score, with 95% intervals
        cov = difference_interval([r["coverage"] for r in cand], [r["coverage"] for r in ref])
        row["coverage_difference"] = (cov["mean"], cov["lo"], cov["hi"])  # as median_difference_interval gives it
        row["score_difference"] = median_difference_interval([r["score"] for r in cand], [r["score"] for r in ref])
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


def markdown(rows: list[dict], reference=REFERENCE, candidate=CANDIDATE, check: str = "sbx") -> str:
    c = CHECKS[check]
    names = ", ".join(method_label(a, es) for a, es in c["methods"])
    config = "the paper configuration (SB2's settings)" if c["sb2_settings"] else "the first reproduction's configuration"
    lines = [
        f"## `{check}`: `{candidate}` against `{reference}`",
        "",
        f"Candidate runs by `python -m pathrl.experiments.backend_check --run {check}`: "
        f"`reproduce(seeds={c['seeds']}, methods=<{names}>, backend='{c['backend']}', "
        f"sb2_settings={c['sb2_settings']})`, "
        f"{config}, the same settings on both sides (the sb2 preset), "
        "no exploring starts. A candidate value is *within* when it lies in the [min, max] of the reference "
        "runs. Ends at: G2 when at least half of a run's 10 evaluation episodes end there, else G1 "
        "(at least half there), else neither. The same seed number is not the same run on two backends.",
        "",
        "| method | backends (ref / cand) | runs | ends at: reference | ends at: candidate | same seeds, reference "
        "| coverage %: reference [min, max] | candidate | within | score: reference [min, max] | candidate "
        "| within | coverage: cand - ref, means [95%] | score: cand - ref, medians [95%] | ms per env step (ref / cand) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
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
            f"| {_interval(r['coverage_difference'])} | {_interval(r['score_difference'])} "
            f"| {1e3 * r['reference_seconds_per_step']:.2f} / {1e3 * r['candidate_seconds_per_step']:.2f} |"
        )
    all_in = all(r["coverage_within"] == r["score_within"] == r["candidate_runs"]
                 == r["candidate_outcomes_seen_in_reference"] for r in rows)
    same = [r["method"] for r in rows if not any(_excludes_zero(r[k]) for k in ("coverage_difference", "score_difference"))]
    lines += ["", "Every candidate run within the reference's seed spread on coverage and score, and ending at a "
              f"goal the reference runs also end at: **{'yes' if all_in and rows else 'no'}**.",
              "No difference between the backends' distributions detected (both intervals include 0): "
              f"{', '.join(same) or 'none'}; a difference where an interval excludes 0: "
              f"{', '.join(r['method'] for r in rows if r['method'] not in same) or 'none'}."]
    if len(rows) < len(c["methods"]):
        lines.append(f"Only {len(rows)} of the {len(c['methods'])} methods have runs in both folders so far.")
    return "\n".join(lines) + "\n"


def _interval(iv) -> str:
    mean, lo, hi = iv
    return f"{mean:+.1f} [{lo:+.1f}, {hi:+.1f}]"


def _excludes_zero(iv) -> bool:
    _, lo, hi = iv
    return lo > 0 or hi < 0


def report() -> str:
    """Every check of :data:`CHECKS` that has runs in both of its folders, as one page."""
    parts = ["# Does the backend change the science?", "",
             "Made by `python -m pathrl.experiments.backend_check`; one section per faster backend.", ""]
    for check, c in CHECKS.items():
        rows = compare(c["reference"], c["candidate"])
        if rows:
            parts.append(markdown(rows, c["reference"], c["candidate"], check))
    return "\n".join(parts)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", choices=sorted(CHECKS), help="run (or resume) this check's candidate runs first")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes for --run (default 1)")
    ap.add_argument("--out", default=str(OUT), help=f"the table file (default {OUT})")
    args = ap.parse_args(argv)
    if args.run:
        run_candidates(args.run, jobs=args.jobs)
    text = report()
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
