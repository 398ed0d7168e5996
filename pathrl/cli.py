"""The command line: ``pathrl reproduce | grade | assign | autograder``.

Each subcommand is a thin face over one library function; see ``pathrl <command> --help``. A bad
argument (a ValueError or an OSError from the library) ends the command with one line,
``pathrl <command>: <message>``, and exit status 2; ``PATHRL_TRACEBACK=1`` shows the traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

DESCRIPTION = """\
pathrl: reinforcement learning for control and path following, a notebook-first course.

Reproduce the two papers' experiments, grade exercise notebooks, generate the student notebooks
and build the Gradescope autograder. Run `pathrl <command> --help` for a command's arguments."""

#: What ``reproduce`` lists at its end: its tables and figures.
OUTPUT_SUFFIXES = (".md", ".csv", ".png", ".svg", ".pdf")


def _fail(cmd: str, msg: str) -> int:
    """Print ``pathrl <cmd>: <msg>`` to stderr and return the exit status of a bad argument, 2."""
    print(f"pathrl {cmd}: {msg}", file=sys.stderr)
    return 2


def _message(e: Exception) -> str:
    """One line for an error: an OSError names its file and what is wrong with it."""
    if isinstance(e, OSError) and e.filename is not None:
        return f"{e.filename}: {e.strerror or e}"
    return " ".join(str(e).split()) or type(e).__name__


def _outputs(folder: Path, since: float) -> list[Path]:
    """The tables and figures written in ``folder`` (or its subfolders) since ``since``, sorted."""
    return sorted(p for p in folder.rglob("*")
                  if p.suffix in OUTPUT_SUFFIXES and p.is_file() and p.stat().st_mtime >= since)


def _reproduce(args) -> int:
    from pathrl.resources import results_dir, results_root

    if args.experiment != "exploration" and (args.extensions or (args.report_only and args.ablation is None)):
        return _fail("reproduce", "--extensions and --report-only are for the exploration experiment "
                                  "(--report-only also for --ablation)")
    if args.experiment != "exploration" and (args.backend or args.dask or args.scheduler or args.round1_settings):
        return _fail("reproduce", "--backend, --dask, --scheduler and --round1-settings are for the exploration "
                                  "experiment")
    if args.ablation is not None:
        if args.experiment != "exploration" and args.steps is not None:
            return _fail("reproduce", "--steps is not an option of --ablation (its budget is the paper's)")
    if args.first_seed and (args.experiment != "exploration" or args.ablation is None):
        return _fail("reproduce", "--first-seed is an option of exploration --ablation")
    if args.controls is not None:
        if args.experiment != "exploration" or args.ablation is None:
            return _fail("reproduce", "--controls is an option of exploration --ablation")
        if not Path(args.controls).is_dir():
            return _fail("reproduce", f"--controls {args.controls}: no such folder (the reproduction's results)")
    quick = args.quick or None
    if args.out is None and args.results is not None and args.ablation is None:
        args.out = results_dir(args.experiment, quick=bool(args.quick), root=args.results)
    started = time.time() - 1.0  # file times may be rounded down
    if args.experiment == "exploration" and args.ablation is not None:
        from pathrl.experiments.exploration_ablations import reproduce_ablation

        reproduce_ablation(args.ablation, seeds=args.seeds, steps=args.steps, jobs=args.jobs, quick=args.quick,
                           out=args.out, report_only=args.report_only, controls=args.controls,
                           first_seed=args.first_seed)
    elif args.experiment == "exploration":
        from pathrl.experiments.exploration import EXTENSIONS, METHODS, reproduce

        methods = METHODS + EXTENSIONS if args.extensions else None
        reproduce(seeds=args.seeds, steps=args.steps, jobs=args.jobs, quick=args.quick, out=args.out,
                  methods=methods, report_only=args.report_only, backend=args.backend,
                  scheduler="local" if args.dask else args.scheduler, sb2_settings=not args.round1_settings)
    elif args.ablation is not None:
        from pathrl.experiments.path_following_ablations import reproduce as ablation

        ablation(args.ablation, seeds=args.seeds, jobs=args.jobs, quick=args.quick, out=args.out,
                 report_only=args.report_only)
    else:
        from pathrl.experiments.path_following import reproduce

        reproduce(seeds=args.seeds, steps=args.steps, jobs=args.jobs, quick=quick, out=args.out)
    folder = Path(args.out) if args.out is not None else results_root()
    written = _outputs(folder, started) if folder.is_dir() else []
    print(f"tables and figures written under {folder}:" if written else f"no tables or figures written under {folder}")
    for p in written:
        print(f"  {p}")
    return 0


def _grade(args) -> int:
    from pathrl.grading.grader import grade_command

    return grade_command(args.submission, results=args.results, gradebook=args.gradebook, unit=args.unit)


def _assign(args) -> int:
    from pathrl.grading.assign import assign

    assign(args.source, args.target)
    return 0


def _autograder(args) -> int:
    from pathrl.grading.checks import UNITS
    from pathrl.grading.gradescope import build_autograder

    if args.unit not in UNITS:
        what = "--unit is required" if args.unit is None else f"unknown unit {args.unit!r}"
        return _fail("autograder", f"{what} (one autograder per Gradescope assignment); the units are "
                                   f"{', '.join(sorted(UNITS))}")
    print(build_autograder(args.out, unit=args.unit))
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse's parser, but a usage error is one line too: ``pathrl <command>: <message>``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _integer(text: str, low: int) -> int:
    kind = "a positive integer" if low == 1 else f"an integer >= {low}"
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {kind}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be {kind}, got {value}")
    return value


def _count(text: str) -> int:
    """A positive integer argument (``--seeds``, ``--steps``, ``--jobs``)."""
    return _integer(text, 1)


def _index(text: str) -> int:
    """A non-negative integer argument (``--first-seed``)."""
    return _integer(text, 0)


def build_parser() -> argparse.ArgumentParser:
    from pathrl import __version__
    from pathrl.resources import ENV_VAR

    p = _Parser(prog="pathrl", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"pathrl {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="<command>")

    r = sub.add_parser("reproduce", help="rerun a paper's experiments (resumable)",
                       description="Run (or resume) a paper's experiments and write their tables, figures and README.")
    r.add_argument("experiment", choices=["exploration", "path-following"],
                   help="exploration: the PPS paper (Table 2, Figure 3); path-following: the path-following paper")
    r.add_argument("--seeds", type=_count, default=None, help="independent runs per method (default: the paper's)")
    r.add_argument("--steps", type=_count, default=None, help="env steps per run (default: the paper's)")
    r.add_argument("--jobs", type=_count, default=1, help="parallel processes (default: 1)")
    r.add_argument("--quick", action="store_true", help="tiny budgets, for a smoke run")
    r.add_argument("--results", default=None, metavar="DIR",
                   help=f"the results folder (default: ${ENV_VAR}, else results/ of the checkout, else ./results)")
    r.add_argument("--out", default=None,
                   help="output folder (default: <results>/<experiment>, or <results>/<experiment>-quick with --quick; "
                        "<experiment> is exploration or path_following)")
    r.add_argument("--extensions", action="store_true",
                   help="exploration: also run our PPS extensions (PPS + fine-tuning, PPS with SB3 nets) and their "
                        "controls (online SAC for twice the steps; online SAC with SB3 nets)")
    r.add_argument("--ablation", default=None,
                   choices=["exit_trap", "backend_check", "figure3", "rotation", "curriculum", "ppo_update",
                            "pps_budget", "ddpg_obs_clip", "timeout_terminal", "net_size", "batch_size", "pps_horizon30",
                            "sac_init", "sac_init_fused", "sac_sb2_fused", "ddpg_sb2_nets", "ddpg_sb2_noise", "pps_ft_bootstrap",
                            "pps_ft_long", "pps_ft_b256", "es_at_rest", "pps_sb2_sac", "pps_ft_tree", "pps_ft_tree_b256",
                            "pps_ft_net256"],
                   help="run one named ablation into <results>/<experiment>/ablations/NAME (path-following: exit_trap, "
                        "backend_check, figure3, rotation, curriculum, ppo_update; exploration: pps_budget, ddpg_obs_clip, timeout_terminal, "
                        "net_size, batch_size, pps_horizon30, sac_init, sac_init_fused, sac_sb2_fused, ddpg_sb2_nets, ddpg_sb2_noise, "
                        "pps_ft_bootstrap, pps_ft_long, pps_ft_b256, es_at_rest, pps_sb2_sac, pps_ft_tree, pps_ft_tree_b256, pps_ft_net256, "
                        "5 seeds by default)")
    r.add_argument("--first-seed", type=_index, default=0, metavar="K",
                   help="exploration --ablation: seeds K, K+1, ... (default 0); a test on seeds that chose none of "
                        "its settings")
    r.add_argument("--controls", default=None, metavar="DIR",
                   help="exploration --ablation: the folder of the reproduction's runs to use as controls "
                        "(default: <results>/exploration); a control not there runs into --out")
    r.add_argument("--report-only", action="store_true",
                   help="exploration or --ablation: run nothing, write the tables and plots of the runs finished so far")
    r.add_argument("--backend", choices=["sb3", "sbx", "fused"], default=None,
                   help="exploration: run every agent on SB3 (torch) or sbx (JAX; pip install -e '.[fast]'), "
                        "or the online runs on the fused JAX loop (pathrl.rl.fused; PPS then on the faster "
                        "of the two); default: the faster one installed per algorithm, finished runs keep theirs")
    r.add_argument("--round1-settings", action="store_true",
                   help="exploration: the first reproduction's configuration, without the SB2 settings that the "
                        "presets cannot carry (time-limit ends as terminal; DDPG's observation clip)")
    cluster = r.add_mutually_exclusive_group()
    cluster.add_argument("--dask", action="store_true",
                         help="exploration: run the jobs on a local Dask cluster of --jobs worker processes")
    cluster.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                         help="exploration: run the jobs on the Dask cluster of this scheduler (README); the "
                              "results come back and are written into --out here")
    r.set_defaults(func=_reproduce)

    g = sub.add_parser("grade", help="grade a submission notebook, or every notebook in a folder",
                       description="Grade a submission notebook, or every notebook in a folder, and print the report.")
    g.add_argument("submission", help="a notebook (.ipynb), or a folder of notebooks")
    g.add_argument("--results", default=None, help="where to write Gradescope's results.json")
    g.add_argument("--gradebook", default=None, help="CSV gradebook path, when grading a folder")
    g.add_argument("--unit", default=None, help="grade only this unit's notebook (e.g. 01_bellman); others are ignored")
    g.set_defaults(func=_grade)

    a = sub.add_parser("assign", help="generate student notebooks from solution notebooks",
                       description="Generate the student notebooks from the solution notebooks (answers removed).")
    a.add_argument("source", help="the folder of solution notebooks (e.g. solutions/)")
    a.add_argument("target", help="the folder to write the student notebooks to (e.g. exercises/)")
    a.set_defaults(func=_assign)

    ag = sub.add_parser("autograder", help="Gradescope autograder", description="Gradescope's autograder.")
    ag_sub = ag.add_subparsers(dest="action", required=True, metavar="<action>")
    b = ag_sub.add_parser("build", help="write the autograder zip",
                          description="Write the zip to upload as Gradescope's autograder.")
    b.add_argument("--out", default="autograder.zip", help="the zip to write (default: autograder.zip)")
    b.add_argument("--unit", default=None, help="the unit this Gradescope assignment grades (required), e.g. 01_bellman")
    b.set_defaults(func=_autograder)
    return p


def main(argv=None) -> int:
    """Run ``pathrl argv`` and return its exit status (argparse's usage errors, ``--help`` and
    ``--version`` included, so that a caller in Python gets a status rather than SystemExit)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2
    cmd = " ".join(filter(None, (args.command, getattr(args, "action", None))))
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as e:
        if os.environ.get("PATHRL_TRACEBACK"):
            raise
        return _fail(cmd, _message(e))


if __name__ == "__main__":
    sys.exit(main())
