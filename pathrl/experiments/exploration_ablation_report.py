"""The report of an ablation of the PPS reproduction (:mod:`pathrl.experiments.exploration_ablations`):
its table (``README.md``, ``table.csv``), its figure (``returns.png``; for ``pps_budget`` also the
critic trace, ``trace.png``) and ``summary.json``, written from the finished runs and their controls.

A variant is compared with its control (the same method, seeds and settings but the one change) by
the difference of median returns and its 95% bootstrap interval
(:func:`~pathrl.analysis.evaluation.median_difference_interval`); the change is settled when the
interval excludes 0, and with fewer than :data:`MIN_RUNS_FOR_INTERVAL` runs a side there is no
interval and nothing is settled. Coverage is compared in both readings of the grid
(:func:`~pathrl.experiments.exploration_report.table2_coverage`), and against the paper's Table 2
cell of the control's method (within ±5 points, as ``claims.md`` checks it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pathrl.analysis.path_metrics import MIN_RUNS_FOR_MEAN_INTERVAL, difference_interval
from pathrl.experiments.exploration import PAPER_COVERAGE, method_label
from pathrl.experiments.exploration_report import (
    COVERAGE_TOLERANCE,
    _write_csv,
    claim_verdict,
    table2_coverage,
)

#: The median return a PPS variant must reach to "beat the paper for real" (issue 16, item 4).
TARGET_MEDIAN = 105.0


#: The fewest runs a side for which a 95% interval of a difference of medians is given. Below it
#: no interval can be honest: the widest interval n runs give for a median, [min, max], misses the
#: true median with probability 2^(1-n) for any continuous distribution (n = 5: 6.25%), so a
#: distribution-free 95% interval needs n >= 6; a percentile bootstrap over fewer runs is only
#: their spread (2 runs: "holds" for any two runs above their control's). With fewer runs the
#: difference is given without an interval, and its verdict is "not settled" at best.
MIN_RUNS_FOR_INTERVAL = 6


def _interval(a, b):
    """The difference of medians of ``a`` and ``b`` and its 95% bootstrap interval, or the
    difference alone (``None`` bounds) when a side has fewer than :data:`MIN_RUNS_FOR_INTERVAL` runs."""
    from pathrl.analysis.evaluation import median_difference_interval

    if min(len(a), len(b)) < MIN_RUNS_FOR_INTERVAL:
        return (float(np.median(a) - np.median(b)) if len(a) and len(b) else None), None, None
    return median_difference_interval(a, b)


def format_difference(d, lo, hi, min_runs: int = MIN_RUNS_FOR_INTERVAL) -> str:
    """A difference with its 95% interval, "+1.2 [+0.3, +2.0]"; the difference alone, saying why, when
    there is no interval (fewer than ``min_runs`` runs a side: :data:`MIN_RUNS_FOR_INTERVAL` for a difference
    of medians, :data:`~pathrl.analysis.path_metrics.MIN_RUNS_FOR_MEAN_INTERVAL` for a coverage change, a difference of means); "-" when unmeasured."""
    if d is None:
        return "-"
    if lo is None:
        return f"{d:+.1f} (no interval: fewer than {min_runs} runs a side)"
    return f"{d:+.1f} [{lo:+.1f}, {hi:+.1f}]"


def _mean(values):
    values = [v for v in values]
    if not values or None in values:
        return None
    return float(np.mean(values))


def _pct(v) -> str:
    return "not stored" if v is None else f"{v:.1f}%"


def _variant_row(v, pairs) -> dict:
    runs = [r for _, _, r, _ in pairs if r is not None]
    controls = [c for _, _, r, c in pairs if c is not None]
    scores, base = [float(r["score"]) for r in runs], [float(c["score"]) for c in controls]
    d, lo, hi = _interval(scores, base)
    cov_v = [table2_coverage(r) for r in runs]
    cov_c = [table2_coverage(c) for c in controls]
    cov_d = difference_interval([c["box"] for c in cov_v], [c["box"] for c in cov_c])  # means, as Table 2's
    row = {
        "variant": v.label,
        "control": method_label(*v.control),
        "runs": len(runs),
        "control_runs": len(controls),
        "median": float(np.median(scores)) if scores else None,
        "control_median": float(np.median(base)) if base else None,
        "difference": d, "low": lo, "high": hi,
        "settled": None if lo is None else bool(lo > 0 or hi < 0),
        "g2": sum(bool(r["reaches_g2"]) for r in runs),
        "control_g2": sum(bool(c["reaches_g2"]) for c in controls),
        "coverage_box": _mean([c["box"] for c in cov_v]),
        "control_coverage_box": _mean([c["box"] for c in cov_c]),
        "coverage_difference": _finite_or_none(cov_d["mean"]), "coverage_low": _finite_or_none(cov_d["lo"]),
        "coverage_high": _finite_or_none(cov_d["hi"]),
        "coverage_visited": _mean([c["visited"] for c in cov_v]),
        "control_coverage_visited": _mean([c["visited"] for c in cov_c]),
        "paper_coverage": PAPER_COVERAGE.get(tuple(v.control)),
        "scores": scores, "control_scores": base,
    }
    grids = {r.get("bins") for r in runs} | {c.get("bins") for c in controls}
    if len(grids) > 1:  # e.g. online SAC for 4e5 steps on its own grid of 282 bins: no Table 2 cell
        row.update(coverage_difference=None, coverage_low=None, coverage_high=None,
                   grid=sorted({r.get("bins") for r in runs}), control_grid=sorted({c.get("bins") for c in controls}))
        row["cell"] = (f"not comparable: its coverage is on a grid of {', '.join(map(str, row['grid']))} bins a "
                       f"dimension, its control's on {', '.join(map(str, row['control_grid']))}")
    else:
        row["cell"] = _cell_text(row)
    return row


def _finite_or_none(x):
    return float(x) if x is not None and np.isfinite(x) else None


def _coverage_change(row) -> str:
    """The variant's coverage over the box minus its control's, in points, with its interval and
    whether it holds."""
    d, lo, hi = row["coverage_difference"], row["coverage_low"], row["coverage_high"]
    return format_difference(d, lo, hi, MIN_RUNS_FOR_MEAN_INTERVAL) + (" **holds**" if lo is not None and (lo > 0 or hi < 0) else "")


def _cell_text(row) -> str:
    """What the variant does to its control's Table 2 cell."""
    paper = row["paper_coverage"]
    if paper is None or row["coverage_box"] is None or row["control_coverage_box"] is None:
        return "-"
    def near(x):
        return abs(x - paper) <= COVERAGE_TOLERANCE
    ours, theirs = row["coverage_box"], row["control_coverage_box"]
    moved = f"{theirs:.1f}% -> {ours:.1f}% (paper {paper:.1f}%)"
    if near(ours) and not near(theirs):
        return f"brings the cell within ±{COVERAGE_TOLERANCE:g}: {moved}"
    if near(theirs) and not near(ours):
        return f"moves the cell out of ±{COVERAGE_TOLERANCE:g}: {moved}"
    return f"{'within' if near(ours) else 'outside'} ±{COVERAGE_TOLERANCE:g} either way: {moved}"


def _es_claims(rows_by_control: dict) -> list[str]:
    """Figure 3's exploring-starts claims recomputed with the variants' runs, where an ablation
    has a variant with and without exploring starts of one algorithm."""
    lines = []
    for algo, better_without in (("ddpg", True), ("ppo", False), ("sac", False)):
        plain, es = rows_by_control.get((algo, False)), rows_by_control.get((algo, True))
        if plain is None or es is None or not plain["scores"] or not es["scores"]:
            continue
        a, b = (plain, es) if better_without else (es, plain)
        d, lo, hi = _interval(a["scores"], b["scores"])
        what = (f"{method_label(algo)} scores higher without exploring starts" if better_without
                else f"{method_label(algo)} gains from exploring starts")
        lines.append(f"- With this change, \"{what}\": {claim_verdict(d, lo, hi)} "
                     f"(difference of medians {format_difference(d, lo, hi)}; the reproduction's own verdict is in "
                     "`../../claims.md`).")
    return lines


def _plot_returns(rows, path, title):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    data, labels = [], []
    for r in rows:
        for scores, label in ((r["control_scores"], r["control"]), (r["scores"], r["variant"])):
            if scores:
                data.append(scores)
                labels.append(label)
    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(data)), 4))
    if data:
        ax.boxplot(data)
        ax.set_xticks(range(1, len(data) + 1), labels, rotation=20, ha="right", fontsize=8)
        for i, d in enumerate(data, start=1):
            ax.scatter(np.full(len(d), i), d, s=10, color="0.3", zorder=3)
    ax.set_ylabel("score (mean of 10 evaluation returns)")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _leads(ablation, pairs, control_dirs) -> list[dict]:
    """``ablation.extra["leads"]``: for each ``(variant key, other)`` the difference of medians of the
    variant's runs and ``other``'s over the same seeds, with its 95% interval and its verdict.
    ``other`` is a variant key of the ablation, ``"ABLATION:KEY"`` (a variant of another ablation,
    read from its folder beside this one's, ``control_dirs[0]``), or a method ``(algo, exploring
    starts)`` of the reproduction, read from ``control_dirs`` at the variant's env steps."""
    def runs_of(key):
        return {s: r for v, s, r, _ in pairs if v.key == key and r is not None}

    rows = []
    for key, other in ablation.extra.get("leads", ()):
        mine = runs_of(key)
        if isinstance(other, str) and ":" in other:
            theirs, label = _sibling_runs(other, sorted(mine), Path(control_dirs[0]).parent)
        elif isinstance(other, str):
            theirs, label = runs_of(other), next(v.label for v in ablation.variants if v.key == other)
        else:
            steps = next(iter(mine.values()))["steps"] if mine else None
            theirs = {r["seed"]: r for r in _committed(other[0], sorted(mine), None, steps, other[1], control_dirs)}
            label = method_label(*other)
        common = sorted(set(mine) & set(theirs))  # the same seeds: a sibling may have fewer
        a = [float(mine[s]["score"]) for s in common]
        b = [float(theirs[s]["score"]) for s in common]
        d, lo, hi = _interval(a, b)
        rows.append({"variant": next(v.label for v in ablation.variants if v.key == key), "over": label,
                     "runs": len(a), "other_runs": len(b),
                     "median": float(np.median(a)) if a else None, "other_median": float(np.median(b)) if b else None,
                     "difference": d, "low": lo, "high": hi,
                     "verdict": claim_verdict(d, lo, hi) if d is not None else "not measured"})
    return rows


def _sibling_runs(ref: str, seeds, folder: Path) -> tuple[dict, str]:
    """The finished runs of ``seeds`` of variant ``KEY`` of ablation ``ABLATION`` (``ref`` is
    ``"ABLATION:KEY"``), from ``folder / ABLATION``, and that variant's label."""
    from pathrl.experiments.exploration_ablations import ABLATIONS
    from pathrl.experiments.runner import load_result

    name, key = ref.split(":", 1)
    variant = next(v for v in ABLATIONS[name].variants if v.key == key)
    runs = {s: load_result(folder / name, f"{key}-s{s:02d}") for s in seeds}
    return {s: r for s, r in runs.items() if r is not None}, f"{variant.label} (`{name}`)"


def _leads_table(leads) -> list[str]:
    if not leads:
        return []
    lines = ["", "**Leads** (difference of medians over the same seeds, 95% bootstrap interval):", "",
             "| variant | over | runs (its) | median (its) | lead [95% interval] | verdict |", "|---|---|---|---|---|---|"]
    for r in leads:
        med = "-" if r["median"] is None else f"{r['median']:.1f}"
        other = "-" if r["other_median"] is None else f"{r['other_median']:.1f}"
        lines.append(f"| {r['variant']} | {r['over']} | {r['runs']} ({r['other_runs']}) | {med} ({other}) "
                     f"| {format_difference(r['difference'], r['low'], r['high'])} | {r['verdict']} |")
    return lines


def write_ablation(ablation, pairs, out, steps: int, n_seeds: int, command: str, controls: str,
                   control_dirs=()) -> dict:
    """Write ``README.md``, ``table.csv``, the figure(s) and ``summary.json`` of ``ablation`` into
    ``out`` from ``pairs``: ``(variant, seed, result or None, control result or None)``; ``controls``
    names the folder the controls were looked for in (the README says it), ``control_dirs`` the
    folders a lead's reproduction runs are read from (:func:`_leads`)."""
    out = Path(out)
    if ablation.name == "pps_budget":
        return _write_budget(ablation, pairs, out, steps, n_seeds, command, controls, control_dirs)
    rows = []
    for v in ablation.variants:
        rows.append(_variant_row(v, [p for p in pairs if p[0] is v]))
    _write_csv(out / "table.csv", rows, ["variant", "control", "runs", "control_runs", "median", "control_median",
                                         "difference", "low", "high", "settled", "g2", "control_g2", "coverage_box",
                                         "control_coverage_box", "coverage_difference", "coverage_low",
                                         "coverage_high", "coverage_visited", "control_coverage_visited",
                                         "paper_coverage"])
    _plot_returns(rows, out / "returns.png", f"ablation {ablation.name}: each variant beside its control")
    lines = [
        "| variant | runs | median (control) | difference of medians [95% interval] | runs at G2 (control) "
        "| coverage over the box (control) | coverage change [95% interval] | over the visited range (control) "
        "| Table 2 cell |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        med = "-" if r["median"] is None else f"{r['median']:.1f}"
        cmed = "-" if r["control_median"] is None else f"{r['control_median']:.1f}"
        lines.append(
            f"| {r['variant']} | {r['runs']} (control {r['control_runs']}) | {med} ({cmed}) "
            f"| {format_difference(r['difference'], r['low'], r['high'])} | {r['g2']}/{r['runs']} "
            f"({r['control_g2']}/{r['control_runs']}) | {_pct(r['coverage_box'])} ({_pct(r['control_coverage_box'])}) "
            f"| {_coverage_change(r)} | {_pct(r['coverage_visited'])} ({_pct(r['control_coverage_visited'])}) | {r['cell']} |")
    found = []
    for r in rows:
        if r["difference"] is None:
            found.append(f"- {r['variant']}: no finished runs yet.")
            continue
        way = "raises" if r["difference"] > 0 else "lowers"
        found.append(f"- {r['variant']} {way} the median return by {abs(r['difference']):.1f} against "
                     f"{r['control']} ({format_difference(r['difference'], r['low'], r['high'])}): "
                     + {True: "settled, the interval excludes 0.", False: "not settled, the interval includes 0.",
                        None: "not settled, too few runs for an interval."}[r["settled"]])
    found += _es_claims({tuple(v.control): r for v, r in zip(ablation.variants, rows)})
    leads = _leads(ablation, pairs, control_dirs)
    for r in leads:
        reach = "" if r["median"] is None else (
            f" Its median, {r['median']:.1f}, {'reaches' if r['median'] >= TARGET_MEDIAN else 'is below'} the target of "
            f"{TARGET_MEDIAN:g}.")
        found.append(f"- {r['variant']} over {r['over']}: {r['verdict']} "
                     f"({format_difference(r['difference'], r['low'], r['high'])}).{reach}")
    lines += _leads_table(leads)
    text = _readme(ablation, command, steps, n_seeds, "\n".join(lines), "\n".join(found), ["returns.png"], controls)
    (out / "README.md").write_text(text)
    summary = {"ablation": ablation.name, "steps": steps, "seeds": n_seeds, "rows": rows, "command": command,
               "leads": leads}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _readme(ablation, command, steps, n_seeds, table, found, figures, controls: str) -> str:
    source = f"\nSource read: {ablation.source}.\n" if ablation.source else ""
    return f"""# Ablation `{ablation.name}`

Made by (rerun to resume; finished runs are skipped):

```
{command}
```

{n_seeds} seeds, {steps} env steps per run. Controls: the reproduction's runs of the same seeds
(`{controls}/<method>-s<seed>.json`), used when their job arguments are exactly the
control's, else run into this folder.

**What it changes.** {ablation.changes}
{source}
**What it tests.** {ablation.tests}

{table}

**What it found.**

{found}

Figures: {", ".join(f"`{f}`" for f in figures)}. CSV: `table.csv`. Per-run results: `<variant>-s<seed>.json`
(+ `.npz`, with the raw visited states).
"""


# ------------------------------------------------------------------------------- pps_budget
def _budget_rows(runs, sac) -> list[dict]:
    """One row per budget (and the rule's stop): PPS's scores at it, against ``sac``'s."""
    budgets = sorted({int(b) for r in runs for b in r["scores"]})
    rows = []
    for b in budgets + ["rule"]:
        picks = [r["scores"][str(b)] if b != "rule" else r["rule_score"] for r in runs if b == "rule" or str(b) in r["scores"]]
        if not picks:
            continue
        scores = [p["score"] for p in picks]
        d, lo, hi = _interval(scores, [c["score"] for c in sac])
        q = [p["q_s0"] for p in picks if p["q_s0"] is not None]
        mc = [p["mc_return"] for p in picks if p["mc_return"] is not None]
        rows.append({
            "budget": b if b != "rule" else "rule: " + ", ".join(f"{r['rule_step']:,}" for r in runs),
            "runs": len(picks), "median": float(np.median(scores)), "min": float(np.min(scores)),
            "max": float(np.max(scores)), "g2": sum(bool(p["reaches_g2"]) for p in picks),
            "q_s0_median": float(np.median(q)) if q else None, "mc_median": float(np.median(mc)) if mc else None,
            "vs_sac": d, "low": lo, "high": hi, "verdict": claim_verdict(d, lo, hi) if d is not None else "not measured",
            "scores": scores,
        })
    return rows


def _budget_table(rows, sac) -> list[str]:
    sac_median = float(np.median([c["score"] for c in sac])) if sac else None
    lines = [
        "| budget (gradient steps) | runs | median [min-max] | runs at G2 | Q(s0, pi(s0)), median | Monte-Carlo "
        f"discounted return, median | PPS - SAC ({len(sac)} committed runs, median "
        f"{'-' if sac_median is None else f'{sac_median:.1f}'}) [95% interval] | PPS beats SAC |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        q = "-" if r["q_s0_median"] is None else f"{r['q_s0_median']:.1f}"
        mc = "-" if r["mc_median"] is None else f"{r['mc_median']:.1f}"
        lines.append(f"| {r['budget']} | {r['runs']} | {r['median']:.1f} [{r['min']:.1f}-{r['max']:.1f}] "
                     f"| {r['g2']}/{r['runs']} | {q} | {mc} | {format_difference(r['vs_sac'], r['low'], r['high'])} "
                     f"| {r['verdict']} |")
    return lines


def _budget_groups(runs, sac, selected_on) -> list[tuple[str, list, list]]:
    """``(title, runs, SAC runs)``: all seeds, then, when some seeds lie outside ``selected_on``
    (the seeds a budget was chosen on), those where the budget was chosen and the held-out rest."""
    groups = [("All seeds", runs, sac)]
    held = [r for r in runs if r["seed"] not in selected_on]
    if held and len(held) < len(runs):
        first, last = min(selected_on), max(selected_on)
        groups.append((f"Seeds {first}-{last}, where the budget of 3e5 was chosen",
                       [r for r in runs if r["seed"] in selected_on], [c for c in sac if c["seed"] in selected_on]))
        groups.append((f"Held-out seeds ({len(held)}: {min(r['seed'] for r in held)}-{max(r['seed'] for r in held)}), "
                       "the test of that choice", held, [c for c in sac if c["seed"] not in selected_on]))
    return groups


def _write_budget(ablation, pairs, out, steps, n_seeds, command, controls: str, control_dirs=()) -> dict:
    selected_on = ablation.extra.get("selected_on", range(0))
    runs = [r for _, _, r, _ in pairs if r is not None]
    controls_pps = [c for _, _, _, c in pairs if c is not None]
    sac = _committed("sac", [s for _, s, _, _ in pairs], out, steps, folders=list(control_dirs) or None)
    groups = [(title, _budget_rows(g_runs, g_sac), g_sac) for title, g_runs, g_sac in _budget_groups(runs, sac, selected_on)]
    rows = groups[0][1]
    _write_csv(out / "table.csv", [dict(r, seeds=title) for title, g_rows, _ in groups for r in g_rows],
               ["seeds", "budget", "runs", "median", "min", "max", "g2", "q_s0_median", "mc_median",
                "vs_sac", "low", "high", "verdict"])
    _plot_budget(runs, out / "trace.png")
    _plot_returns([{"control": f"budget {r['budget']}", "control_scores": r["scores"], "variant": "", "scores": []}
                   for r in rows], out / "returns.png", "PPS's score at each gradient budget (one run per seed)")
    lines = []
    for title, g_rows, g_sac in groups:
        lines += ([f"**{title}.**", ""] if len(groups) > 1 else []) + _budget_table(g_rows, g_sac) + [""]
    found = []
    if controls_pps:
        backends = "/".join(sorted({c.get("backend", "sb3") for c in controls_pps}))
        steps_ = "/".join(f"{g:,}" for g in sorted({int(c.get("gradient_steps", 99_900)) for c in controls_pps}))
        found.append(f"- The committed PPS runs of these seeds ({backends}, {steps_} gradient steps) score a median of "
                     f"{np.median([c['score'] for c in controls_pps]):.1f}; this run's budget of 1e5 is its own row "
                     "(the backend and the trace may differ from the committed runs in the last digits).")
    for title, g_rows, _ in groups:
        for r in g_rows:
            reach = " It reaches the target median of 105." if r["median"] >= TARGET_MEDIAN else ""
            where = f"{title.split(',')[0].split(' (')[0]}, budget" if len(groups) > 1 else "Budget"
            found.append(f"- {where} {r['budget']}: median {r['median']:.1f}, {r['g2']}/{r['runs']} runs at G2; "
                         f"against SAC: {r['verdict']}.{reach}")
    text = _readme(ablation, command, steps, n_seeds, "\n".join(lines).rstrip(), "\n".join(found),
                   ["returns.png", "trace.png"], controls)
    (out / "README.md").write_text(text)
    summary = {"ablation": ablation.name, "steps": steps, "seeds": n_seeds, "rows": rows, "command": command,
               "groups": [{"seeds": title, "rows": g_rows} for title, g_rows, _ in groups]}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _committed(algo: str, seeds, out: Path, steps: int, exploring_starts: bool = False, folders=None) -> list[dict]:
    """The reproduction's runs of ``algo`` for ``seeds`` at the ablation's ``steps``, each from the
    first of ``folders`` that holds it (default: the reproduction whose ``ablations/`` folder holds
    ``out``, else ``results/exploration``); none from another budget (a quick ablation is never
    compared with full runs)."""
    from pathrl.experiments.exploration import job_name
    from pathrl.experiments.runner import load_result

    if folders is None:
        folders = [out.parents[1] if out.parent.name == "ablations" else Path("results/exploration")]
    found = []
    for s in seeds:
        runs = [load_result(Path(d), job_name(algo, exploring_starts, s)) for d in folders]
        found += [next((r for r in runs if r is not None and r.get("steps") == steps), None)]
    return [r for r in found if r is not None]


def _plot_budget(runs, path):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for i, r in enumerate(sorted(runs, key=lambda r: r["seed"])):
        tr = r["trace"]
        steps = np.array([t["step"] for t in tr])
        axes[0].plot(steps, [t["return"] for t in tr], lw=0.7, color=f"C{i}", label=f"seed {r['seed']}")
        axes[1].plot(steps, [t["q_s0"] for t in tr], lw=0.8, color=f"C{i}")
        mc = [(t["step"], t["mc_return"]) for t in tr if "mc_return" in t]
        if mc:
            axes[1].plot(*zip(*mc), ls="none", marker=".", color=f"C{i}")
        axes[1].axvline(r["rule_step"], color=f"C{i}", ls=":", lw=0.8)
    axes[0].set_ylabel("evaluation return from (0, 0)")
    axes[0].legend(fontsize=7, ncol=5)
    axes[1].set_ylabel("Q(s0, pi(s0)) (line)\nMonte-Carlo return (dots)")
    axes[1].set_xlabel("SAC gradient steps on the LQR-RRT data (dotted: the budget rule's stop)")
    fig.suptitle("PPS: return and critic against the gradient budget")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
