"""The report of ``pathrl reproduce exploration`` (the PPS paper's Table 2 and Figure 3): the
tables, the paper's claims checked, the plots and the README, written from the finished runs.

:mod:`pathrl.experiments.exploration` runs the jobs (one per method, exploring starts and seed);
this module only reads their results. :func:`write_outputs` writes, into the reproduction's
folder: ``coverage.md``/``coverage.csv`` (Table 2 with the paper's figures beside ours),
``returns.md``/``returns.csv`` (Figure 3's numbers and the runs reaching G2), ``claims.md``,
``runs.md``/``runs.csv`` (each run), ``returns_boxplot.png``, ``occupancy_<method>.png``,
``summary.json`` and ``README.md``.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from pathrl.experiments.exploration import (
    _ALL,
    BASELINES,
    EPISODE_STEPS,
    ONLINE_VARIANTS,
    PAPER_COVERAGE,
    PPS_METHODS,
    method_label,
)
from pathrl.experiments.runner import code_provenance


def summarize(results: dict) -> list[dict]:
    """One row per method: coverage and Figure 3 statistics over its finished runs, and the
    median training episode by which its online runs settled (:func:`settling_episode`)."""
    from itertools import groupby

    from pathrl.analysis.evaluation import settling_episode

    ordered = _ordered_runs(results)
    rows = []
    for key, pairs in groupby(zip(ordered, _run_rows(ordered)), key=lambda p: _method_key(p[0])):
        runs, run_rows = map(list, zip(*pairs))
        cov = np.array([r["coverage"] for r in runs])
        scores = np.array([r["score"] for r in runs])
        paper = PAPER_COVERAGE.get(key)
        settled = [settling_episode(r["episode_returns"]) for r in runs if len(r.get("episode_returns", ()))]
        settled = [e for e in settled if e is not None]
        short = [row["short_of_goal"] for row in run_rows if row["short_of_goal"] is not None]
        # how much a run's score depends on where its training stopped: the spread of its 10 evaluations
        spread = [float(np.std(r["returns"])) for r in runs if len(r.get("returns", ())) > 1]
        readings = [table2_coverage(r) for r in runs]
        rows.append(
            {
                "method": method_label(*key),
                "algo": key[0],
                "exploring_starts": key[1],
                "runs": len(runs),
                **_coverage_readings(readings),
                # env interaction per run: the planner's steps (or online SAC's) plus any fine-tuning
                "env_steps": int(max(r["steps"] + (r.get("finetune_steps") or 0) for r in runs)),
                "coverage_mean": float(cov.mean()),
                "coverage_std": float(cov.std(ddof=1)) if len(cov) > 1 else 0.0,
                "coverage_min": float(cov.min()),
                "coverage_max": float(cov.max()),
                "paper_coverage": paper,
                "coverage_minus_paper": None if paper is None else float(cov.mean() - paper),
                "return_median": float(np.median(scores)),
                "return_mean": float(scores.mean()),
                "return_min": float(scores.min()),
                "return_max": float(scores.max()),
                "runs_reaching_g2": int(sum(r["reaches_g2"] for r in runs)),
                "episodes_at_g2": int(sum(r["n_g2"] for r in runs)),
                "episodes_at_g1": int(sum(r["n_g1"] for r in runs)),
                "episodes": int(sum(len(r["goals"]) for r in runs)),
                "settling_episode_median": float(np.median(settled)) if settled else None,
                "short_of_goal_median": float(np.median(short)) if short else None,
                "evaluation_sd_median": float(np.median(spread)) if spread else None,
                "seconds_per_step": float(np.mean([r["seconds_per_step"] for r in runs])),
                "job_seconds": float(sum(r.get("wall_seconds", 0.0) for r in runs)),
                "backends": run_backends(runs),
                "scores": scores.tolist(),
                "g2_flags": [bool(r["reaches_g2"]) for r in runs],
                "sb2_job_settings": all(bool(r.get("timeout_as_terminal")) for r in runs),
            }
        )
    return rows


def table2_coverage(result: dict) -> dict:
    """One run's coverage in Table 2's readings, from what the run stored: ``box`` (percent of
    non-empty bins over the state box), ``visited`` (over the visited range), both on the
    reproduction's common grid of ``bins`` per dimension (141 for 1e5 steps) and counting every
    state the method visited (online steps included); ``own_grid`` on the grid of its own state
    count (``own_bins``), for a run that visits more states than the others. ``counted`` says which
    states. A value the run did not store is None ("not stored"): runs made before the raw states
    were kept have no visited-range reading, "SAC, twice the steps" no 141-bin one, and "PPS +
    fine-tuning" counted only its tree (its online states were not recorded)."""
    from pathrl.analysis.coverage import n_bins

    factor = ONLINE_VARIANTS.get(result["algo"], (None, None, 1))[2]
    # a run of the reproduction's own budget made its grid for it; a longer variant (sac_2x) is put
    # on the grid of the budget it is the control of
    bins = n_bins(int(result["steps"]) // factor) if factor != 1 else int(result.get("bins", n_bins(int(result["steps"]))))
    counted = result.get("states_counted")
    if counted is None:  # made before the raw states were stored
        counted = {"pps": "tree", "pps_sb3": "tree", "pps_ft": "tree only (online not recorded)"}.get(
            result["algo"], "training")
    complete = not counted.startswith("tree only")
    stored_bins = int(result.get("bins", bins))
    box = float(result["coverage"]) if stored_bins == bins and complete else None
    own, own_bins = result.get("coverage_own_grid"), result.get("bins_own_grid")
    if own is None and stored_bins != bins:
        own, own_bins = float(result["coverage"]), stored_bins
    visited = result.get("coverage_visited")
    return {"box": box, "visited": None if visited is None else float(visited), "bins": bins,
            "own_grid": own, "own_bins": own_bins, "counted": counted}


def _coverage_readings(readings: list[dict]) -> dict:
    """Mean and sd over runs of each reading of :func:`table2_coverage` (None: not stored by some run)."""
    out = {"bins": readings[0]["bins"], "states_counted": readings[0]["counted"],
           "bins_own_grid": readings[0]["own_bins"]}
    for name in ("box", "visited", "own_grid"):
        values = [r[name] for r in readings]
        stored = None not in values
        a = np.asarray(values, dtype=np.float64) if stored else None
        out[f"coverage_{name}_mean"] = float(a.mean()) if stored else None
        out[f"coverage_{name}_std"] = (float(a.std(ddof=1)) if len(a) > 1 else 0.0) if stored else None
        out[f"coverage_{name}_values"] = a.tolist() if stored else None
    return out


def per_run(results: dict) -> list[dict]:
    """One row per finished run, in the order of :func:`summarize` and then by seed: its score
    (Figure 3), coverage (Table 2), where it ends (:func:`~pathrl.analysis.evaluation.run_outcome`),
    how far short of that goal, and its wall time and commit. The per-seed view behind the
    medians, so paired seeds can be compared."""
    return _run_rows(_ordered_runs(results))


def _method_key(result: dict) -> tuple:
    """A run's method: (algo, exploring starts), the key of :func:`method_label` and of the tables."""
    return result["algo"], bool(result["exploring_starts"])


def _ordered_runs(results: dict) -> list[dict]:
    """The finished runs in method order (``_ALL``), then by seed: the order of every table."""
    order = {m: i for i, m in enumerate(_ALL)}
    return sorted((r for r in results.values() if r is not None),
                  key=lambda r: (order.get(_method_key(r), 99), _method_key(r), r["seed"]))


def _run_rows(runs: list[dict]) -> list[dict]:
    from pathrl.analysis.evaluation import distance_short_of_goal, run_outcome

    rows = []
    for r in runs:
        rows.append({
            "method": method_label(*_method_key(r)),
            "algo": r["algo"],
            "exploring_starts": bool(r["exploring_starts"]),
            "seed": int(r["seed"]),
            "score": float(r["score"]),
            "ends_at": run_outcome(r),
            "coverage": float(r["coverage"]),
            "short_of_goal": distance_short_of_goal(r.get("evaluations", ())),
            "wall_minutes": float(r.get("wall_seconds", 0.0)) / 60,
            "commit": ((r.get("code") or {}).get("commit") or "")[:10],
        })
    return rows


def _per_seed_markdown(runs: list[dict]) -> str:
    """Seeds down, methods across: each run's score and where it ends."""
    methods = list(dict.fromkeys(r["method"] for r in runs))
    seeds = sorted({r["seed"] for r in runs})
    cell = {(r["method"], r["seed"]): f"{r['score']:.1f} ({r['ends_at']})" for r in runs}
    lines = [
        "Each run's score (Figure 3: the mean return of its 10 evaluation episodes) and where it ends",
        "(G2 or G1 when at least half of its evaluation episodes end there, else neither). `runs.csv` adds",
        "coverage, the distance short of the goal, wall time and commit.",
        "",
        "| seed | " + " | ".join(methods) + " |",
        "|---:|" + "---:|" * len(methods),
    ]
    lines += [f"| {s} | " + " | ".join(cell.get((m, s), "") for m in methods) + " |" for s in seeds]
    return "\n".join(lines) + "\n"


def busy_seconds(results: dict) -> float:
    """Wall time during which at least one job ran: the length of the union of the jobs'
    ``[started_at, finished_at]`` intervals. Unlike a session's clock it survives interrupted
    sessions, and it leaves out the pauses between resumed ones."""
    spans = sorted((r["started_at"], r["finished_at"]) for r in results.values() if r and "started_at" in r)
    total, end = 0.0, -np.inf
    for a, b in spans:
        if b > end:
            total += b - max(a, end)
            end = b
    return float(total)


def _write_csv(path: Path, rows: list[dict], fields: list[str]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in row.items()})


def _coverage_markdown(rows: list[dict]) -> str:
    """Table 2 in the paper's layout (over the state box), then every method with both readings
    of the grid side by side (:func:`table2_coverage`)."""
    cell = {(r["algo"], r["exploring_starts"]): r for r in rows}
    cols = [a for a in ("ddpg", "ppo", "sac", *PPS_METHODS) if any(k[0] == a for k in cell)]
    bins = rows[0]["bins"] if rows else 141
    lines = [
        f"Final coverage, percent of visited bins of a {bins} x {bins} grid over the state box (Table 2 of the PPS "
        "paper): ours, mean ± sd over the runs [min-max], (paper). Every state a method visited counts, online "
        "steps included; \"not stored\": the runs did not keep what this reading needs (below).",
        "",
        "| | " + " | ".join(method_label(a) for a in cols) + " |",
        "|---" * (len(cols) + 1) + "|",
    ]
    for es, name in ((False, "Non-Ex."), (True, "Ex.")):
        cells = []
        for a in cols:
            r = cell.get((a, es))
            if r is None:
                cells.append("-")
                continue
            paper = "" if r["paper_coverage"] is None else f" ({r['paper_coverage']:.1f}%)"
            if r.get("coverage_box_mean") is None:
                cells.append(f"not stored{paper}")
                continue
            cells.append(
                f"{r['coverage_mean']:.1f}% ± {r['coverage_std']:.1f} [{r['coverage_min']:.1f}-{r['coverage_max']:.1f}]"
                f"{paper}"
            )
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "The paper gives the bin count (sqrt(1e5/5) per dimension), not the grid's range. Two readings, side by "
        f"side, on the same {bins} x {bins} bins for every row: over the state box of Table 1 (|x| <= 10, "
        "|xdot| <= 2.5; `pathrl.analysis.coverage.coverage`), and over the range the run's own states span, as "
        "`np.histogram2d` bins them when given no range (`pathrl.analysis.coverage.visited_range_coverage`). "
        "A method that visits more states than 1e5 also has its coverage on the grid of its own count "
        "(`n_bins(N)`), in its own column. Mean ± sd over the runs.",
        "",
        f"| method | runs | states counted | over the state box, {bins} bins | over the visited range, {bins} bins "
        "| own grid | paper |",
        "|---|---|---|---|---|---|---|",
    ]

    def fmt(r, name):
        mean = r.get(f"coverage_{name}_mean")
        return "not stored" if mean is None else f"{mean:.1f}% ± {r[f'coverage_{name}_std']:.1f}"

    for r in rows:
        own = "-" if r.get("bins_own_grid") is None else f"{fmt(r, 'own_grid')} ({r['bins_own_grid']} bins)"
        paper = "-" if r["paper_coverage"] is None else f"{r['paper_coverage']:.1f}%"
        lines.append(f"| {r['method']} | {r['runs']} | {r.get('states_counted', '-')} | {fmt(r, 'box')} "
                     f"| {fmt(r, 'visited')} | {own} | {paper} |")
    return "\n".join(lines) + "\n"


def _returns_markdown(rows: list[dict], ceiling: float) -> str:
    lines = [
        f"Evaluation returns (Figure 3 of the PPS paper); optimal 100-step return from (0, 0): {ceiling:.1f}",
        "(trajectory optimisation checked in the env, exact to 0.1: `pathrl.bellman.trajectory_optimal_return`).",
        "A run reaches G2 when at least half of its evaluation episodes end within 0.5 of G2.",
        "Settled by: the median training episode by which the runs' learning returns reached 80% of their",
        "final level (`pathrl.analysis.evaluation.settling_episode`; online runs only, 100 env steps an",
        "episode; for PPS + fine-tuning, an episode of its online part).",
        "Short of goal: the median over runs of how far from its goal an evaluation episode ends, of those",
        "ending at a goal (`pathrl.analysis.evaluation.distance_short_of_goal`).",
        "Sd within a run: the median over runs of the standard deviation of a run's 10 evaluation returns,",
        "taken 10 episodes (PPS: checkpoints) apart; how much a score depends on where training stopped.",
        "",
        "| method | runs | median | mean | min | max | runs reaching G2 | episodes at G2 | episodes at G1"
        " | settled by | short of goal | sd within a run |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def fmt(value, spec):
        return "-" if value is None else format(value, spec)

    for r in rows:
        lines.append(
            f"| {r['method']} | {r['runs']} | {r['return_median']:.1f} | {r['return_mean']:.1f} | {r['return_min']:.1f}"
            f" | {r['return_max']:.1f} | {r['runs_reaching_g2']}/{r['runs']} | {r['episodes_at_g2']}/{r['episodes']}"
            f" | {r['episodes_at_g1']}/{r['episodes']} | {fmt(r.get('settling_episode_median'), '.0f')}"
            f" | {fmt(r.get('short_of_goal_median'), '.3f')} | {fmt(r.get('evaluation_sd_median'), '.1f')} |"
        )
    return "\n".join(lines) + "\n"


#: How close to each cell of Table 2 our coverage must be, in percentage points (issue 4).
COVERAGE_TOLERANCE = 5.0
#: The margin of Figure 3's "about equal" claim (PPS against SAC + ES), in return points: the
#: difference of medians must lie within ±10. A quarter of the 40 points between an episode that
#: ends at G1 (at most about 74) and the ceiling (about 115): a gap smaller than going to the
#: wrong goal, larger than where a run stops (PPS's sd within a run is about 8). Fixed before the
#: verdicts were computed; it is a choice, stated so that a reader can apply another.
EQUIVALENCE_MARGIN = 10.0
#: The verdicts of a claim (issue 16): "holds" when its 95% interval excludes the claimed
#: boundary on the claimed side, "not settled" when the estimate favours the claim but the
#: interval reaches the boundary, "does not hold" otherwise; "not measured" without runs.
VERDICTS = ("holds", "not settled", "does not hold", "not measured")


def claim_verdict(estimate, low, high, threshold: float = 0.0) -> str:
    """The verdict of "the quantity exceeds ``threshold``" from its ``estimate`` and 95%
    interval ``[low, high]``: "holds" if ``low > threshold``, "not settled" if only ``estimate >
    threshold``, else "does not hold" (a tie is no win). ``low``/``high`` None (no interval, e.g.
    one run): "not settled" at best. ``estimate`` None: "not measured"."""
    if estimate is None:
        return "not measured"
    if low is not None and high is not None and low > high:
        raise ValueError(f"the interval must have low <= high, got [{low}, {high}]")
    if estimate <= threshold:
        return "does not hold"
    return "holds" if low is not None and low > threshold else "not settled"


def within_verdict(estimate, low, high, lower: float, upper: float) -> str:
    """The verdict of "the quantity lies within [``lower``, ``upper``]": "holds" if its whole 95%
    interval does, "not settled" if only ``estimate`` does, else "does not hold"."""
    if estimate is None:
        return "not measured"
    if not lower <= estimate <= upper:
        return "does not hold"
    inside = low is not None and high is not None and lower <= low and high <= upper
    return "holds" if inside else "not settled"


def bootstrap_interval(values, statistic=np.mean, level: float = 0.95, n_resamples: int = 10_000,
                       seed: int = 0) -> tuple[float, float, float]:
    """``statistic(values)`` and its percentile bootstrap interval at ``level`` (the runs resampled
    with replacement ``n_resamples`` times, from a generator seeded with ``seed``)."""
    a = np.asarray(values, dtype=np.float64).ravel()
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"values must be a non-empty sequence of finite numbers, got {values!r}")
    rng = np.random.default_rng(seed)
    boot = statistic(a[rng.integers(0, a.size, (n_resamples, a.size))], axis=1)
    low, high = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return float(statistic(a)), float(low), float(high)


def _interval_text(diff, low, high) -> str:
    return f"difference {diff:+.1f}, 95% bootstrap interval [{low:+.1f}, {high:+.1f}]"


def _median_claim(name, r, base, label, base_label, threshold=0.0, margin=None) -> dict:
    """A claim on the difference of medians ``r - base``: above ``threshold``, or within
    ±``margin`` when ``margin`` is given."""
    from pathrl.analysis.evaluation import median_difference_interval

    if r is None or base is None:
        return {"claim": name, "verdict": "not measured", "evidence": "no runs"}
    evidence = (f"{label} {r['return_median']:.1f} (median of {r['runs']} runs) against {base_label} "
                f"{base['return_median']:.1f} (of {base['runs']})")
    diff, low, high = r["return_median"] - base["return_median"], None, None
    if r.get("scores") and base.get("scores"):
        diff, low, high = median_difference_interval(r["scores"], base["scores"])
        evidence += "; " + _interval_text(diff, low, high)
    if margin is None:
        verdict = claim_verdict(diff, low, high, threshold)
    else:
        verdict = within_verdict(diff, low, high, -margin, margin)
        evidence += f"; margin ±{margin:g}"
    return {"claim": name, "verdict": verdict, "evidence": evidence}


def _g2_claim(name, r, base, label, base_label) -> dict:
    """A claim that ``r``'s runs reach G2 more often than ``base``'s: the difference of the
    fractions of runs, with a bootstrap interval when the rows carry each run's outcome."""
    if r is None or base is None:
        return {"claim": name, "verdict": "not measured", "evidence": "no runs"}
    evidence = (f"{label} {r['runs_reaching_g2']:d} of {r['runs']} runs against {base_label} "
                f"{base['runs_reaching_g2']:d} of {base['runs']}")
    diff = r["runs_reaching_g2"] / r["runs"] - base["runs_reaching_g2"] / base["runs"]
    low = high = None
    if r.get("g2_flags") and base.get("g2_flags"):
        a, b = (np.asarray(x["g2_flags"], dtype=np.float64) for x in (r, base))
        rng = np.random.default_rng(0)
        boot = (a[rng.integers(0, a.size, (10_000, a.size))].mean(axis=1)
                - b[rng.integers(0, b.size, (10_000, b.size))].mean(axis=1))
        low, high = (float(q) for q in np.quantile(boot, [0.025, 0.975]))
        evidence += f"; difference of fractions {diff:+.2f}, 95% bootstrap interval [{low:+.2f}, {high:+.2f}]"
    return {"claim": name, "verdict": claim_verdict(diff, low, high), "evidence": evidence}


#: Table 2's two readings of the paper's grid (:func:`table2_coverage`), as the claims name them.
GRID_READINGS = {"box": "over the state box", "visited": "over the visited range"}


def _coverage_claims(cell: dict) -> list[dict]:
    """Each Table 2 cell within ±:data:`COVERAGE_TOLERANCE` points of the paper's, under each
    reading of the grid (:data:`GRID_READINGS`; a reading no run stored is left out), and PPS at
    least the paper's 79.3% over the state box: each on the mean over runs with its bootstrap
    interval."""
    claims = []
    for reading, words in GRID_READINGS.items():
        if reading != "box" and not any(r.get(f"coverage_{reading}_values") for r in cell.values()):
            continue
        for key, paper in PAPER_COVERAGE.items():
            claims.append(_coverage_cell_claim(cell.get(key), key, paper, reading, words))
    pps, paper = cell.get(("pps", False)), PAPER_COVERAGE[("pps", False)]

    name = f"PPS coverage >= the paper's {paper:.1f}%"
    if pps is None:
        claims.append({"claim": name, "verdict": "not measured", "evidence": "no runs"})
    else:
        mean, low, high = pps.get("coverage_box_mean", pps["coverage_mean"]), None, None
        if pps.get("coverage_box_values"):
            mean, low, high = bootstrap_interval(pps["coverage_box_values"])
        evidence = f"mean {mean:.1f}%, every run {pps['coverage_min']:.1f}-{pps['coverage_max']:.1f}% over {pps['runs']} runs"
        if low is not None:
            evidence += f"; 95% bootstrap interval of the mean [{low:.1f}, {high:.1f}]%"
        claims.append({"claim": name, "verdict": claim_verdict(mean, low, high, paper), "evidence": evidence})
    return claims


def _coverage_cell_claim(r: dict | None, key: tuple, paper: float, reading: str, words: str) -> dict:
    """One Table 2 cell of method ``key`` under one reading of the grid (:func:`_coverage_claims`)."""
    name = (f"{method_label(*key)} coverage {words} within ±{COVERAGE_TOLERANCE:g} points of the paper's "
            f"{paper:.1f}%")
    mean = None if r is None else r.get(f"coverage_{reading}_mean")
    if mean is None and r is not None and reading == "box" and "coverage_box_mean" not in r:
        mean = r.get("coverage_mean")  # a summary row of the state-box reading only
    if mean is None:
        return {"claim": name, "verdict": "not measured", "evidence": "no runs" if r is None else "not stored"}
    low = high = None
    evidence = f"{mean:.1f}% (mean of {r['runs']} runs), {mean - paper:+.1f} points"
    if r.get(f"coverage_{reading}_values"):
        mean, low, high = bootstrap_interval(r[f"coverage_{reading}_values"])
        evidence += f"; 95% bootstrap interval of the mean [{low:.1f}, {high:.1f}]%"
    verdict = within_verdict(mean, low, high, paper - COVERAGE_TOLERANCE, paper + COVERAGE_TOLERANCE)
    return {"claim": name, "verdict": verdict, "evidence": evidence}


#: Figure 3's claims (Section 3 of the PPS paper), each (name, method, baseline, kind): "beats" is
#: a higher median return of ``method`` than ``baseline``, "equal" a difference within
#: ±:data:`EQUIVALENCE_MARGIN`. Keys are (algo, exploring starts).
FIGURE3_CLAIMS = [
    ("PPS beats SAC (no exploring starts) on median return", ("pps", False), ("sac", False), "beats"),
    ("PPS beats DDPG (no exploring starts) on median return", ("pps", False), ("ddpg", False), "beats"),
    ("PPS beats PPO (no exploring starts) on median return", ("pps", False), ("ppo", False), "beats"),
    ("DDPG scores higher without exploring starts than with them (median return)", ("ddpg", False), ("ddpg", True),
     "beats"),
    ("PPO gains from exploring starts (median return)", ("ppo", True), ("ppo", False), "beats"),
    ("SAC gains from exploring starts (median return)", ("sac", True), ("sac", False), "beats"),
    (f"PPS about equal to SAC + ES (difference of medians within ±{EQUIVALENCE_MARGIN:g})", ("pps", False),
     ("sac", True), "equal"),
]


def check_claims(rows: list[dict]) -> list[dict]:
    """The paper's claims, checked against our finished runs: one dict per claim with ``claim``,
    ``verdict`` (one of :data:`VERDICTS`, by :func:`claim_verdict` / :func:`within_verdict` on a
    95% bootstrap interval), ``holds`` (True for "holds", False for "does not hold" and "not
    settled", None when not measured) and ``evidence``.

    - each Table 2 cell within :data:`COVERAGE_TOLERANCE` points of the paper's (interval of the
      mean over runs), and PPS coverage at least the paper's 79.3%;
    - Figure 3's claims (:data:`FIGURE3_CLAIMS`): PPS above each method without exploring starts,
      DDPG better without exploring starts, PPO and SAC better with them, PPS about equal to SAC +
      ES; each on the difference of medians and its interval
      (:func:`~pathrl.analysis.evaluation.median_difference_interval`), and PPS reaching G2 in
      more runs than SAC;
    - each extension above its controls (:data:`BASELINES`), when it has runs.
    """
    cell = {(r["algo"], r["exploring_starts"]): r for r in rows}
    claims = _coverage_claims(cell)
    for name, key, base_key, kind in FIGURE3_CLAIMS:
        r, base = cell.get(key), cell.get(base_key)
        label, base_label = method_label(*key), method_label(*base_key)
        claims.append(_median_claim(name, r, base, label, base_label,
                                    margin=EQUIVALENCE_MARGIN if kind == "equal" else None))
    for algo, baseline in BASELINES:
        r, base = cell.get((algo, False)), cell.get((baseline, False))
        if algo != "pps" and (r is None or (base is None and baseline != "sac")):
            continue  # extensions and their controls are optional
        label, base_label = method_label(algo), method_label(baseline)
        if algo != "pps":
            name = f"{label} beats {base_label} (no exploring starts) on median return"
            claims.append(_median_claim(name, r, base, label, base_label))
        name = f"{label} beats {base_label} (no exploring starts) on runs reaching G2"
        claims.append(_g2_claim(name, r, base, label, base_label))
    for c in claims:
        c["holds"] = {"holds": True, "not measured": None}.get(c["verdict"], False)
    return claims


def _claims_markdown(claims: list[dict]) -> str:
    mark = {"holds": "holds", "not settled": "*not settled*", "does not hold": "**does not hold**",
            "not measured": "not measured"}
    lines = [
        "A claim holds when its 95% bootstrap interval excludes the boundary on the claimed side; it is not "
        "settled when the estimate favours it but the interval reaches the boundary; otherwise it does not "
        f"hold. Coverage cells: the interval of the mean within ±{COVERAGE_TOLERANCE:g} points. \"About equal\": "
        f"the difference of medians within ±{EQUIVALENCE_MARGIN:g} return points "
        "(`pathrl.experiments.exploration_report.EQUIVALENCE_MARGIN`).",
        "",
        "| claim | ours | measured |",
        "|---|---|---|",
    ]
    lines += [f"| {c['claim']} | {mark[c['verdict']]} | {c['evidence']} |" for c in claims]
    return "\n".join(lines) + "\n"


def _grid_points(grid: np.ndarray) -> np.ndarray:
    """Points that rebuild ``grid`` exactly under the same binning: each bin's centre, repeated
    as often as the bin was visited (the runs keep grids, not their 1e5 states)."""
    from pathrl.envs.double_integrator import DEFAULT_LIMITS

    low, high = DEFAULT_LIMITS.state_low, DEFAULT_LIMITS.state_high
    bins = grid.shape[0]
    centres = [low[d] + (np.arange(bins) + 0.5) * (high[d] - low[d]) / bins for d in range(2)]
    ix, iv = np.nonzero(grid)
    counts = grid[ix, iv]
    return np.repeat(np.stack([centres[0][ix], centres[1][iv]], axis=1), counts, axis=0)


def _occupancy_plots(results: dict, out: Path) -> list[str]:
    from pathrl.analysis.plots import plot_occupancy

    grids: dict[tuple, list[np.ndarray]] = {}
    for r in results.values():
        if r is not None:
            grids.setdefault(_method_key(r), []).append(r)
    files = []
    for (algo, es), runs in grids.items():
        label = method_label(algo, es)
        total = np.sum([r["occupancy"] for r in runs], axis=0)
        cov = np.mean([r["coverage"] for r in runs])
        name = f"occupancy_{algo}{'_es' if es else ''}.png"
        title = f"{label}: visits summed over {len(runs)} runs (mean coverage {cov:.1f}%)"
        plot_occupancy(_grid_points(total), bins=total.shape[0], title=title, save=out / name)
        files.append(name)
    return sorted(files)


def run_backends(runs) -> list[str]:
    """The backends that made ``runs`` (their ``"backend"`` record; a run made before backends
    were recorded ran on SB3), sorted."""
    return sorted({r.get("backend") or "sb3" for r in runs})


#: The packages that make up each backend, named with their versions in the README.
BACKEND_PACKAGES = {"sb3": ("torch", "stable-baselines3"), "sbx": ("jax", "jaxlib", "flax", "sbx-rl"),
                    "fused": ("jax", "jaxlib", "optax")}


def _version(package: str) -> str:
    """``package``'s installed version, read from its metadata (nothing is imported), or "not installed"."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"


def _machine(backends=("sb3",)) -> str:
    """The machine writing the report, and the versions installed of the packages of the
    ``backends`` that made the runs (torch and SB3 for "sb3"; jax, jaxlib, flax and sbx for "sbx";
    jax, jaxlib and optax for "fused")."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    software = []
    for backend in sorted(backends):
        names = ", ".join(f"{p} {_version(p)}" for p in BACKEND_PACKAGES[backend])
        software.append(f"{backend} ({names}; 1 thread per job)")
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}; Python {sys.version.split()[0]}; "
        f"backends of the runs: {'; '.join(software)}"
    )


def write_outputs(results: dict, out, steps: int, n_seeds: int) -> dict:
    """Write the tables, plots, ``summary.json`` and README.md for the finished ``results``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pathrl.analysis.evaluation import return_boxplot
    from pathrl.bellman import trajectory_optimal_return

    out = Path(out)
    rows = summarize(results)
    ceiling = float(trajectory_optimal_return(start=(0.0, 0.0), horizon=EPISODE_STEPS))
    cov_fields = [
        "method",
        "exploring_starts",
        "runs",
        "coverage_mean",
        "coverage_std",
        "coverage_min",
        "coverage_max",
        "paper_coverage",
        "coverage_minus_paper",
    ]
    ret_fields = [
        "method",
        "exploring_starts",
        "runs",
        "return_median",
        "return_mean",
        "return_min",
        "return_max",
        "runs_reaching_g2",
        "episodes_at_g2",
        "episodes_at_g1",
        "episodes",
        "settling_episode_median",
        "short_of_goal_median",
        "evaluation_sd_median",
        "seconds_per_step",
    ]
    _write_csv(out / "coverage.csv", rows, cov_fields)
    _write_csv(out / "returns.csv", rows, ret_fields)
    claims = check_claims(rows)
    (out / "coverage.md").write_text(_coverage_markdown(rows))
    (out / "claims.md").write_text(_claims_markdown(claims))
    (out / "returns.md").write_text(_returns_markdown(rows, ceiling))
    runs = per_run(results)
    _write_csv(out / "runs.csv", runs, list(runs[0]) if runs else ["method", "seed"])
    (out / "runs.md").write_text(_per_seed_markdown(runs))
    most = max((r["runs"] for r in rows), default=0)  # methods still part-way say how many runs they have
    fig = return_boxplot(
        {(r["method"] if r["runs"] == most else f"{r['method']}\n({r['runs']} of {most} runs)"): r["scores"] for r in rows},
        ceiling=ceiling, path=out / "returns_boxplot.png",
    )
    plt.close(fig)
    heatmaps = _occupancy_plots(results, out)
    plt.close("all")
    try:
        sessions = json.loads((out / "sessions.json").read_text())
    except (OSError, ValueError):
        sessions = []
    summary = {
        "steps": steps,
        "seeds": n_seeds,
        "ceiling": ceiling,
        "rows": rows,
        "claims": claims,
        "finished_jobs": sum(r is not None for r in results.values()),
        "total_jobs": len(results),
        "job_seconds": float(sum(r.get("wall_seconds", 0.0) for r in results.values() if r is not None)),
        "session_wall_seconds": float(sum(s["wall_seconds"] for s in sessions)),
        "busy_wall_seconds": busy_seconds(results),
        "sessions": sessions,
        "code": code_provenance(results),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "README.md").write_text(_readme(summary, heatmaps, notes=(out / "NOTES.md").exists()))
    return summary


def _readme(summary: dict, heatmaps: list[str], notes: bool = False) -> str:
    rows, sessions = summary["rows"], summary["sessions"]
    notes = "\nWhere and why our numbers differ from the paper's: `NOTES.md`.\n" if notes else ""
    commands = sorted({s["command"] for s in sessions}) or ["pathrl reproduce exploration"]
    longer = [r for r in rows if r["env_steps"] != summary["steps"]]
    longer = " (" + "; ".join(f"{r['method']}: {r['env_steps']}" for r in longer) + ")" if longer else ""
    per_method = "\n".join(
        f"| {r['method']} | {r['runs']} | {', '.join(r.get('backends', ['sb3']))} | {r['seconds_per_step'] * 1e3:.2f} | "
        f"{r['job_seconds'] / 60:.1f} |"
        for r in rows
    )
    backends = sorted({b for r in rows for b in r.get("backends", ["sb3"])}) or ["sb3"]
    return f"""# PPS paper reproduction: exploration (Table 2) and returns (Figure 3)

Made by:

```
{chr(10).join(commands)}
```

(rerun the same command to resume; finished runs are skipped). Settings: {summary["seeds"]} seeds,
{summary["steps"]} env steps per run{longer}, Stable Baselines 2 defaults (`pathrl/rl/agents.py`), 100-step episodes.
{_configuration_text(summary["rows"])}
Jobs finished: {summary["finished_jobs"]} of {summary["total_jobs"]}.

Machine: {_machine(backends)}.

Time: {summary["busy_wall_seconds"] / 3600:.2f} h of wall time during which jobs ran (the union of the
jobs' start-to-finish intervals, so pauses between resumed sessions do not count);
{summary["job_seconds"] / 3600:.2f} CPU-hours of jobs in total. Completed `reproduce` calls: {len(sessions)}
(`sessions.json`, {summary["session_wall_seconds"] / 60:.1f} min); a call cut off by the end of a session
records no entry, but its finished jobs count above.

| method | runs | backend | ms per env step | job minutes (sum) |
|---|---|---|---|---|
{per_method}

## Coverage (Table 2)

{_coverage_markdown(rows)}
CSV: `coverage.csv`. Heatmaps: {", ".join(f"`{h}`" for h in heatmaps)}.

## Returns (Figure 3)

{_returns_markdown(rows, summary["ceiling"])}
Box plot: `returns_boxplot.png` (the dashed line is the optimal return, `pathrl.bellman.trajectory_optimal_return`).
CSV: `returns.csv`. Each run's score, seed by seed: `runs.md` and `runs.csv`. Per-run results:
`<method>-s<seed>.json` (+ `.npz`: occupancy grid, training returns; runs made since issue 16 also keep
their raw visited states, float32). Ablations, one change at a time: `ablations/<name>/README.md`
(`pathrl reproduce exploration --ablation NAME`, `pathrl.experiments.exploration_ablations`).

## The paper's claims, checked (`claims.md`)

{_claims_markdown(summary.get("claims", []))}
## Code that made the runs

{_code_markdown(summary.get("code", []))}{notes}"""


def _configuration_text(rows: list[dict]) -> str:
    """Which of SB2's settings outside the presets (``SB2_JOB_SETTINGS``) the runs carry."""
    with_sb2 = [r["method"] for r in rows if r.get("sb2_job_settings")]
    if not with_sb2:
        return ("The first reproduction's configuration: time limits bootstrapped as SB3 does, no observation clip "
                "(`--round1-settings`).")
    return ("The paper configuration adds SB2's settings that no SB3 constructor argument holds "
            "(`pathrl.experiments.exploration.SB2_JOB_SETTINGS`, each with its source line): a time-limit end is "
            "terminal for PPO, DDPG and SAC, and DDPG's networks see the observation clipped to ±5. Runs carrying "
            f"them: {', '.join(with_sb2)}.")


def _code_markdown(rows: list[dict]) -> str:
    """The table of :func:`pathrl.experiments.runner.code_provenance`, for the README."""
    words = {True: "yes", False: "no", None: "unknown"}
    lines = [
        "Each run records the commit it was made by (`\"code\"` in its json). A resumed reproduction",
        "skips finished runs whatever code made them, so this says which runs came from which code.",
        "",
        "| commit | uncommitted changes in `pathrl/` | runs | `pathrl/` as checked out now |",
        "|---|---|---|---|",
    ]
    for r in rows:
        commit = f"`{r['commit'][:10]}`" if r["commit"] else "not recorded (made before the record)"
        now = words[r["same_as_now"]]
        if r["same_as_now"] is False:
            files = ", ".join(f"`{f.removeprefix('pathrl/')}`" for f in r.get("changed", []))
            now = f"**no**: changed since, {files}" if files else "**no**"
        lines.append(f"| {commit} | {words[r['dirty']]} | {r['jobs']} | {now} |")
    return "\n".join(lines) + "\n"
