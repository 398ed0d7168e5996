"""Ablations of the PPS reproduction: one named change at a time, to settle each miss of Table 2
and Figure 3 of the PPS paper (issue 16).

``pathrl reproduce exploration --ablation NAME [--seeds 5]`` calls :func:`reproduce_ablation`.
Each ablation (:data:`ABLATIONS`) runs its variants as :class:`~pathrl.experiments.runner.Job`\\ s
into ``results/exploration/ablations/<NAME>/`` (resumable: finished runs are skipped) and compares
each with its control: the run of the reproduction with the same seed and settings but for the one
change. A control is read from the reproduction's folder (``results/exploration``) when a run
made with exactly the control's job arguments is there, and run into the ablation's folder
otherwise (always in quick mode). The table (``README.md`` and ``table.csv``) gives, per variant,
the median return, the runs reaching G2 and the coverage (both readings of the grid,
:func:`~pathrl.experiments.exploration_report.table2_coverage`) beside its control's, the
difference of medians with its 95% bootstrap interval and its verdict
(:func:`~pathrl.experiments.exploration_report.claim_verdict`), and what that says about the cell
the ablation was made for. ``returns.png`` draws the returns.

``pps_budget`` is one run per seed: PPS trained for the largest budget, probed along the way
(:func:`run_pps_budget`), scored at each budget and at the budget rule's stop
(:func:`pathrl.rl.pps.critic_settled_step`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pathrl._checks import check_int
from pathrl.config import quick_mode
from pathrl.experiments.exploration import (
    EPISODE_STEPS,
    N_EVAL,
    make_jobs,
    method_label,
)
from pathrl.experiments.runner import Job, load_result, run_jobs
from pathrl.resources import relative_to_cwd

#: The action noise of ``ddpg_sb2_noise``: Spinning Up's ``act_noise`` default (``spinup/algos/pytorch/ddpg/
#: ddpg.py``, ``ddpg()``), one guess at the noise the paper's DDPG must have had; the paper gives none.
SB2_NETS_NOISE_SIGMA = 0.1
#: The discount of the SB2 SAC settings, for the Monte-Carlo return the critic is compared with.
GAMMA = 0.99
#: The seeds on which the PPS budget of 3e5 gradient steps was chosen (the ``pps_budget`` sweep of
#: session 9): later seeds are its held-out test, reported apart.
BUDGET_CHOSEN_ON = range(11)
#: Steps of the rollout whose discounted return the critic's Q(s0) is compared with (0.99^1000 ~ 4e-5).
MC_STEPS = 1000


@dataclass(frozen=True)
class PerStep:
    """A job argument given as a multiple of the ablation's env steps (``factor * steps``), so that a
    variant's budgets shrink with quick mode's: ``PerStep(3)`` is 3e5 at the paper's 1e5 steps."""

    factor: int

    def of(self, steps: int) -> int:
        return int(self.factor * steps)


@dataclass(frozen=True)
class Variant:
    """One changed run of an ablation: ``key`` (job name stem), ``label``, the job function and the
    keyword arguments it adds to (or changes in) its control's job, and ``control``, the
    reproduction's method it is compared with, ``(algo, exploring starts)``, without the job
    arguments named in ``control_drop`` (a control at the settings of an earlier reproduction)."""

    key: str
    label: str
    control: tuple
    change: dict
    fn: str = "pathrl.experiments.exploration:run_online"
    control_drop: tuple = ()


@dataclass(frozen=True)
class Ablation:
    """A named ablation: what it changes (``changes``), the cell or claim it tests (``tests``), its
    variants, and the Table 2 cells whose paper figure a variant's coverage is checked against."""

    name: str
    changes: str
    tests: str
    variants: tuple
    source: str = ""
    extra: dict = field(default_factory=dict)


_SB2 = "https://github.com/hill-a/stable-baselines, commit 259f278"


def _pps_ft_bootstrapped(key: str, label: str, finetune: int, control_key: str, overrides=None,
                         suffix: str = "") -> tuple:
    """PPS + fine-tuning at the settings the ablations of seeds 0-10 support (3e5 offline gradient
    steps, ``pps_budget``; time-limit ends bootstrapped, ``timeout_terminal``) with ``finetune`` x 1e5
    online steps, and online SAC bootstrapped for the same env interaction (1 + ``finetune``) x 1e5;
    ``overrides`` (SAC's constructor arguments, ``suffix`` in the SAC label) go to both."""
    more = {} if overrides is None else {"overrides": overrides}
    return (
        Variant(key, label, ("pps", False), {**_pps_ft_change(finetune), **more}, "pathrl.experiments.exploration:run_pps"),
        Variant(control_key, f"SAC, {1 + finetune}e5 steps, bootstrapped{suffix}", ("sac", False),
                _sac_bootstrapped(1 + finetune, overrides)),
    )


def _pps_ft_change(finetune: int) -> dict:
    """PPS's change into a fine-tuned PPS: 3e5 offline gradient steps (``pps_budget``), then
    ``finetune`` x 1e5 online steps that bootstrap through a time-limit end (``timeout_terminal``)."""
    return {"gradient_steps": PerStep(3), "finetune_steps": PerStep(finetune), "timeout_as_terminal": False,
            "method": "pps_ft"}


def _sac_bootstrapped(factor: int, overrides=None) -> dict:
    """Online SAC's change into SAC for ``factor`` x 1e5 env steps, bootstrapped through a time-limit
    end, with SAC's constructor ``overrides`` if given."""
    return {"steps": PerStep(factor), "timeout_as_terminal": False,
            **({} if overrides is None else {"overrides": overrides})}


#: ``pps_ft_long``'s change to PPS: 3e5 offline gradient steps, then 3e5 fine-tuning steps, bootstrapped.
_PPS_FT_LONG = _pps_ft_change(3)


def _pps_ft_leads(key: str, control_key: str) -> tuple:
    """A fine-tuned PPS's leads: over SAC with the same env interaction, over SAC + ES and over SAC."""
    return (key, control_key), (key, ("sac", True)), (key, ("sac", False))

ABLATIONS: dict[str, Ablation] = {
    a.name: a
    for a in (
        Ablation(
            "pps_budget",
            "PPS's offline gradient budget: one run per seed trained to 1e6 gradient steps at the paper's settings, "
            "scored (Figure 3's 10 evaluations, 1000 steps apart) at 1e5, 3e5 and 1e6 steps and where the budget rule "
            "stops (`pathrl.rl.pps.critic_settled_step`: Q(s0) changes < 1% over 1e4 steps, capped at 1e6); the "
            "critic's Q(s0, pi(s0)) traced against the Monte-Carlo discounted return of the policy from s0.",
            "Figure 3: PPS at or below SAC at our budget of 99,900 gradient steps (as many as online SAC makes); is "
            "the critic undertrained? The budget of 3e5 was chosen on seeds 0-10 (the one budget whose lead over SAC "
            "excluded 0 there), so seeds from 11 on are its held-out test, reported apart.",
            # its control is PPS at the budget it questions (99,900, as many as online SAC makes), not the one
            # the paper configuration took from it (PPS_GRADIENT_STEPS_PER_TRANSITION)
            (Variant("pps_budget", "PPS, budget sweep", ("pps", False), {},
                     "pathrl.experiments.exploration_ablations:run_pps_budget", control_drop=("gradient_steps",)),),
            # also_runs: the reproduction's runs the report compares with besides the control, run into the
            # ablation's folder for seeds the reproduction lacks (the held-out seeds from 22 on)
            extra={"selected_on": BUDGET_CHOSEN_ON, "also_runs": (("sac", False),)},
        ),
        Ablation(
            "ddpg_obs_clip",
            "DDPG without SB2's observation clip. The paper configuration has it (`SB2_JOB_SETTINGS`): SB2's DDPG "
            "networks saw the observation clipped to ±5 (`observation_range=(-5., 5.)`, `normalize_observations=False`, "
            "stable_baselines/ddpg/ddpg.py lines 201-202 and 356-359), so x = 5 and G2 at x = 6 looked alike. The "
            "variant lets the networks see the raw observation, as the first reproduction did.",
            "Table 2's DDPG cells (round 1: 13.6% against 15.5%; + ES 65.4% against 59.0%) and Figure 3's DDPG claims.",
            (
                Variant("ddpg_noclip", "DDPG, no obs clip", ("ddpg", False), {"obs_clip": None}),
                Variant("ddpg_es_noclip", "DDPG + ES, no obs clip", ("ddpg", True), {"obs_clip": None}),
            ),
            source=_SB2,
        ),
        Ablation(
            "timeout_terminal",
            "PPO, DDPG and SAC bootstrapping through a time-limit end, as SB3 does, instead of storing it as terminal "
            "as SB2 did (one `done`: ppo2.py lines 511-519 cut GAE at it, ddpg.py lines 410 and 919 and sac.py line 429 "
            "store it as terminal; the paper configuration has SB2's, `SB2_JOB_SETTINGS`), with and without exploring "
            "starts.",
            "Table 2's online cells and Figure 3's claims on them (round 1: PPO + ES below PPO, 67.5 against 71.6).",
            tuple(
                Variant(f"{algo}{'_es' if es else ''}_bootstrap", f"{method_label(algo, es)}, time limit bootstrapped",
                        (algo, es), {"timeout_as_terminal": False})
                for algo in ("ppo", "ddpg", "sac") for es in (False, True)
            ),
            source=_SB2,
        ),
        Ablation(
            "net_size",
            "Network size alone: SAC's actor and critics [256, 256] instead of SB2's [64, 64], batch kept at 64, "
            "for PPS and for online SAC (its control for the bigger nets).",
            "Figure 3: does PPS, SB3 nets' gain (81.5 against 56.8) come from capacity?",
            (
                Variant("pps_net256", "PPS, [256, 256] nets", ("pps", False),
                        {"overrides": {"policy_kwargs": {"net_arch": [256, 256]}}}, "pathrl.experiments.exploration:run_pps"),
                Variant("sac_net256", "SAC, [256, 256] nets", ("sac", False),
                        {"overrides": {"policy_kwargs": {"net_arch": [256, 256]}}}),
            ),
        ),
        Ablation(
            "batch_size",
            "Batch size alone: SAC's batch 256 instead of SB2's 64, networks kept at [64, 64], for PPS and for "
            "online SAC.",
            "Figure 3: does PPS, SB3 nets' gain come from the 4x samples per gradient step?",
            (
                Variant("pps_batch256", "PPS, batch 256", ("pps", False), {"overrides": {"batch_size": 256}},
                        "pathrl.experiments.exploration:run_pps"),
                Variant("sac_batch256", "SAC, batch 256", ("sac", False), {"overrides": {"batch_size": 256}}),
            ),
        ),
        Ablation(
            "pps_horizon30",
            "PPS end to end with the LQR-RRT's steering horizon at 30 steps (3 s) instead of 10: the coverage sweep "
            "(NOTES.md) puts the paper's 79.3% between horizons 20 (82.9%) and 40 (75.1%).",
            "Table 2's PPS cell (85.9% against 79.3%), and whether the horizon changes Figure 3's PPS.",
            (Variant("pps_h30", "PPS, steering horizon 30", ("pps", False), {"horizon": 30},
                     "pathrl.experiments.exploration:run_pps"),),
        ),
        Ablation(
            "pps_ft_bootstrap",
            "PPS + fine-tuning at the settings the ablations of seeds 0-10 support: 3e5 offline gradient steps "
            "(`pps_budget`), then 1e5 online steps of fine-tuning that bootstrap through a time-limit end "
            "(`timeout_terminal`: +36.2 for SAC + ES). Its control is the reproduction's PPS (1e5 tree transitions, "
            "99,900 gradient steps); the one with the same env interaction (2e5 steps) is online SAC for 2e5 steps, "
            "bootstrapped as well. Made for seeds 11 on (`--first-seed 11`), which chose none of its settings.",
            "Issue 16, item 4: a PPS variant at a median of at least 105, with its lead over SAC + ES, SAC and "
            "the control with the same env interaction.",
            _pps_ft_bootstrapped("pps_ft_boot", "PPS (3e5) + fine-tuning, bootstrapped", 1, "sac_2x_boot"),
            extra={"leads": _pps_ft_leads("pps_ft_boot", "sac_2x_boot")},
        ),
        Ablation(
            "pps_ft_long",
            "`pps_ft_bootstrap` with three times the fine-tuning: 3e5 offline gradient steps, then 3e5 online steps "
            "of fine-tuning that bootstrap through a time-limit end. The length was fixed before the run, from "
            "`pps_ft_bootstrap`'s training returns, still rising at its end (1e5 steps): the mean over the last 100 "
            "episodes is above the 100 before's in 9 of 11 runs. It is the one length tried. Its control with the same env interaction (4e5 steps: the tree's 1e5 and 3e5 online) "
            "is online SAC for 4e5 steps, bootstrapped as well. Seeds 11 on, as `pps_ft_bootstrap`.",
            "Issue 16, item 4: a PPS variant at a median of at least 105 (`pps_ft_bootstrap`: 98.7), with its lead "
            "over SAC + ES, SAC and the control with the same env interaction.",
            _pps_ft_bootstrapped("pps_ft_long", "PPS (3e5) + 3e5 fine-tuning, bootstrapped", 3, "sac_4x_boot"),
            extra={"leads": _pps_ft_leads("pps_ft_long", "sac_4x_boot")},
        ),
        Ablation(
            "pps_ft_b256",
            "`pps_ft_long` (3e5 offline gradient steps, then 3e5 online steps of fine-tuning that bootstrap through a "
            "time-limit end) with SAC's batch at 256, SB3's default (`stable_baselines3/sac/sac.py`, `batch_size: int = "
            "256`), instead of SB2's 64, offline and online. Chosen before this run by a pilot on another method and "
            "other seeds: online SAC + ES bootstrapped for 4e5 steps on the fused backend, seeds 0-3, where batch 256 "
            "scored 108.99, 107.19, 107.72, 107.10 against batch 64's 109.43, 104.87, 107.26, 103.77, and a target "
            "entropy of -3 (106.54, 104.95, 103.18, 103.65) and a learning rate of 1e-4 (100.43, 97.25, 102.64, 98.43) scored "
            "lower; those three were the ones tried. Its controls take the same batch: online SAC for the same 4e5 env "
            "steps, bootstrapped, and the same with exploring starts, the strongest online reference. Seeds 11-21, "
            "as `pps_ft_long`, so the two pair seed by seed.",
            "Issue 16, item 4: a PPS variant at a median of at least 105 (`pps_ft_long`: 104.3, its training levelled "
            "off), with its lead over SAC + ES, SAC and the control with the same env interaction.",
            (*_pps_ft_bootstrapped("pps_ft_b256", "PPS (3e5) + 3e5 fine-tuning, bootstrapped, batch 256", 3,
                                   "sac_4x_boot_b256", {"batch_size": 256}, ", batch 256"),
             Variant("sac_es_4x_boot_b256", "SAC + ES, 4e5 steps, bootstrapped, batch 256", ("sac", True),
                     _sac_bootstrapped(4, {"batch_size": 256}))),
            extra={"leads": (*_pps_ft_leads("pps_ft_b256", "sac_4x_boot_b256"), ("pps_ft_b256", "sac_es_4x_boot_b256"))},
        ),
        Ablation(
            "pps_ft_net256",
            "`pps_ft_long` (3e5 offline gradient steps, then 3e5 online steps of fine-tuning that bootstrap through a "
            "time-limit end, on sbx) with SAC's actor and critics at [256, 256] instead of SB2's [64, 64], batch kept at "
            "64, offline and online. Fixed before its run from `net_size` (seeds 0-10): [256, 256] networks alone raise "
            "the offline PPS by +16.6 [+3.2, +31.4], the one change of the ablations so far whose gain to PPS holds, "
            "while `pps_ft_long`'s training returns had levelled off 10-20 below the optimum. Seeds 11-21, as "
            "`pps_ft_long`, so the two pair seed by seed and the change is the networks alone.",
            "Issue 16, item 4: a PPS variant at a median of at least 105 (`pps_ft_long`: 104.3), with its lead over "
            "SAC + ES, SAC and online SAC with the same env interaction (`pps_ft_long`'s, 4e5 steps bootstrapped, at "
            "[64, 64]: online SAC with [256, 256] networks gained +2.8 [-0.9, +10.9] in `net_size`, not settled, and "
            "stayed at G1), and its lead over the strongest online reference, online SAC + ES bootstrapped for the same "
            "4e5 env steps (`pps_ft_tree`'s, seeds 11-17 only; this lead was added after the first two seeds, and "
            "the variant itself was not changed).",
            (Variant("pps_ft_net256", "PPS (3e5) + 3e5 fine-tuning, bootstrapped, [256, 256] nets", ("pps", False),
                     {**_PPS_FT_LONG, "overrides": {"policy_kwargs": {"net_arch": [256, 256]}}},
                     "pathrl.experiments.exploration:run_pps"),),
            extra={"leads": (("pps_ft_net256", "pps_ft_long:sac_4x_boot"), ("pps_ft_net256", ("sac", True)),
                             ("pps_ft_net256", ("sac", False)), ("pps_ft_net256", "pps_ft_long:pps_ft_long"),
                             ("pps_ft_net256", "pps_ft_tree:sac_es_4x_boot"))},
        ),
        Ablation(
            "es_at_rest",
            "Exploring starts read as a position uniform over [-10, 10] with the robot at rest (velocity 0), instead of "
            "the whole state uniform over the box of Table 1. The paper says only \"the initial state of the double "
            "integrator is sampled uniformly\" (Section 4); a state is (x, xdot). The same change for DDPG, PPO and "
            "SAC, on the fused backend (`pathrl.rl.fused.env.ES_AT_REST`).",
            "Table 2's three exploring-starts cells, all above the paper's: DDPG + ES 64.8% (59.0%), PPO + ES 72.5% "
            "(60.9%), SAC + ES 66.5% (61.0%), and Figure 3's claims on exploring starts. One reading that moved all "
            "three toward the paper's would explain them together; no ablation so far explains PPO + ES.",
            tuple(Variant(f"{algo}_es_rest", f"{label} + ES at rest", (algo, True), {"es_at_rest": True})
                  for algo, label in (("ddpg", "DDPG"), ("ppo", "PPO"), ("sac", "SAC"))),
        ),
        Ablation(
            "pps_sb2_sac",
            "PPS's offline SAC is SB2's SAC v1 with SB2's initialisation (`SAC(algorithm=\"sb2\", net_init=\"sb2\")` "
            "on the fused backend, `run_pps(backend=\"fused\")`), at the paper configuration's budget of 3e5 gradient "
            "steps, instead of sbx's SAC v2. With `sac_sb2_fused` (online SAC and SAC + ES on the same SAC v1) it is "
            "the paper configuration with SB2's own SAC for every SAC of Figure 3.",
            "Figure 3's PPS claims under the SAC the paper ran: PPS (v1) against SAC (v1) and SAC + ES (v1) of "
            "`sac_sb2_fused`, the same seeds. The reproduction keeps sbx's SAC v2 for PPS and the fused SAC v2 online.",
            (Variant("pps_sb2", "PPS, SB2's SAC (fused)", ("pps", False),
                     {"backend": "fused", "init": "sb2", "sac_algorithm": "sb2"}, "pathrl.experiments.exploration:run_pps"),),
            source=_SB2,
            extra={"leads": (("pps_sb2", "sac_sb2_fused:sac_sb2"), ("pps_sb2", "sac_sb2_fused:sac_es_sb2"),
                             ("pps_sb2", ("sac", False)))},
        ),
        Ablation(
            "pps_ft_tree",
            "`pps_ft_long` (3e5 offline gradient steps, then 3e5 online steps of fine-tuning that bootstrap through a "
            "time-limit end) on the fused backend, with every fine-tuning episode starting at a state of the tree, drawn "
            "uniformly, instead of at (0, 0) (`run_pps(finetune_starts=\"tree\")`); evaluations still start at (0, 0). "
            "The planner steered the simulator from each of those states, so a simulator can be reset there; a real robot "
            "cannot be put in a uniform exploring start. Made after `pps_ft_b256`'s first three seeds showed no gain, and "
            "after online SAC + ES, bootstrapped for the same 4e5 env steps, scored 106.8-109.8 on the same seeds, above "
            "PPS + fine-tuning from (0, 0): the fine-tuning's start states were the one difference left. Controls: the "
            "same PPS fine-tuned from (0, 0) on the fused backend (the change alone; `pps_ft_long` ran on sbx), and online "
            "SAC + ES bootstrapped for the same 4e5 env steps (the same env interaction, with exploring starts).",
            "Issue 16, item 4: a PPS variant at a median of at least 105 (`pps_ft_long`: 104.3), with its lead over "
            "SAC + ES, SAC and the controls with the same env interaction.",
            (Variant("pps_ft_tree", "PPS (3e5) + 3e5 fine-tuning from the tree's states, bootstrapped (fused)",
                     ("pps", False), {**_PPS_FT_LONG, "backend": "fused", "finetune_starts": "tree"},
                     "pathrl.experiments.exploration:run_pps"),
             Variant("pps_ft_fused", "PPS (3e5) + 3e5 fine-tuning, bootstrapped (fused)", ("pps", False),
                     {**_PPS_FT_LONG, "backend": "fused"}, "pathrl.experiments.exploration:run_pps"),
             Variant("sac_es_4x_boot", "SAC + ES, 4e5 steps, bootstrapped", ("sac", True), _sac_bootstrapped(4))),
            extra={"leads": (("pps_ft_tree", "pps_ft_fused"), ("pps_ft_tree", "sac_es_4x_boot"),
                             ("pps_ft_tree", "pps_ft_long:sac_4x_boot"), ("pps_ft_tree", ("sac", True)),
                             ("pps_ft_tree", ("sac", False)))},
        ),
        Ablation(
            "pps_ft_tree_b256",
            "`pps_ft_tree` (3e5 offline gradient steps, then 3e5 fine-tuning steps from the tree's states, bootstrapped, "
            "fused) with SAC's batch at 256, SB3's default, offline and online: the two changes that lifted online SAC + "
            "ES (batch 256: 106.8, 108.0, 109.8 on seeds 11-13 in `pps_ft_b256`, against 103.0 and 105.2 at batch 64 "
            "on seeds 11-12 in `pps_ft_tree`; exploring starts, which the tree's states stand in for). Fixed after those "
            "runs and after `pps_ft_tree`'s first two seeds (103.6, 99.8), before any run of its own.",
            "Issue 16, item 4: a PPS variant at a median of at least 105, with its lead over SAC + ES, SAC and online "
            "SAC with the same env interaction (`pps_ft_long`'s, at batch 64: online SAC from (0, 0) stays at G1, "
            "74.7 at either batch on seeds 11-13).",
            (Variant("pps_ft_tree_b256", "PPS (3e5) + 3e5 fine-tuning from the tree's states, bootstrapped, batch 256 "
                     "(fused)", ("pps", False), {**_PPS_FT_LONG, "backend": "fused", "finetune_starts": "tree",
                                                  "overrides": {"batch_size": 256}},
                     "pathrl.experiments.exploration:run_pps"),),
            extra={"leads": (("pps_ft_tree_b256", "pps_ft_long:sac_4x_boot"), ("pps_ft_tree_b256", ("sac", True)),
                             ("pps_ft_tree_b256", ("sac", False)), ("pps_ft_tree_b256", "pps_ft_tree:pps_ft_tree"),
                             ("pps_ft_tree_b256", "pps_ft_long:pps_ft_long"))},
        ),
        Ablation(
            "sac_init",
            "SAC's backend and its networks' initialisation, apart. The control is the reproduction's SAC on the "
            "backend that made it: sbx in results/exploration (flax `Dense`: LeCun-normal kernels, zero biases), "
            "the fused JAX loop in results/exploration-fused (PyTorch's `nn.Linear` init: Kaiming-uniform kernels, "
            "uniform non-zero biases, `pathrl.rl.fused.nets.torch_linear_init`). Two variants run SAC on SB3, with "
            "PyTorch's init and initialised as SB2's `tf.layers.dense` (Glorot-uniform kernels, zero biases: "
            "stable_baselines/common/tf_layers.py line 57, sac/policies.py lines 198, 201, 252 and 256; "
            "`pathrl.rl.initialisation`). On the fused reproduction the initialisation alone is `sac_init_fused`.",
            "Table 2's SAC cell (20.4% in the paper): the backend check found sbx's SAC covering 18-24% against "
            "SB3's 7.8-17.7% at the first configuration. Against the fused controls `sac_sb3` changes the backend "
            "only (PyTorch's init on both) and `sac_sb3_sb2init` both; against sbx controls both change the backend.",
            (
                Variant("sac_sb3", "SAC on SB3 (PyTorch's init)", ("sac", False), {"backend": "sb3"}),
                Variant("sac_sb3_sb2init", "SAC on SB3, SB2's init", ("sac", False), {"backend": "sb3", "init": "sb2"}),
            ),
            source=_SB2,
        ),
        Ablation(
            "sac_init_fused",
            "SAC on the fused backend initialised as SB2's `tf.layers.dense` (Glorot-uniform kernels, zero biases: "
            "stable_baselines/common/tf_layers.py line 57, sac/policies.py lines 198, 201, 252 and 256; "
            "`pathrl.rl.fused.nets.glorot_uniform_init`) against the fused reproduction's SAC (PyTorch's "
            "`nn.Linear` init: Kaiming-uniform kernels, uniform non-zero biases): the initialisation is the one "
            "change.",
            "Table 2's SAC cells (20.4% and, with exploring starts, 61.0% in the paper; the fused reproduction's "
            "SAC covers 12.0%, mean of 22 runs, 9.0-18.4, and 66.5%; sbx's SAC, zero biases too, covered 8.9 "
            "[5.4, 12.3] points more than SB3's at the first configuration). Is it the initialisation?",
            (Variant("sac_sb2init", "SAC, SB2's init (fused)", ("sac", False), {"backend": "fused", "init": "sb2"}),
             Variant("sac_es_sb2init", "SAC + ES, SB2's init (fused)", ("sac", True), {"backend": "fused", "init": "sb2"})),
            source=_SB2,
        ),
        Ablation(
            "sac_sb2_fused",
            "SB2's whole SAC on the fused backend, its algorithm and its initialisation (`SAC(algorithm=\"sb2\", "
            "net_init=\"sb2\")`, `pathrl.rl.fused.sac`), against the fused reproduction's SAC (SB3's SAC v2 with "
            "PyTorch's `nn.Linear` init). SB2's SAC is SAC v1 (stable_baselines/sac/sac.py and sac/policies.py): a "
            "state-value network V (policies.py lines 238-243) whose Polyak average V' is the only target network "
            "(sac.py lines 205-209 and 261-273), beside Q1 and Q2 and no target Q networks; the Q target "
            "r + (1 - done) gamma V'(s') (lines 216-219); V's target min(Q1, Q2) - alpha log pi at the policy's "
            "sample (lines 213 and 247); the policy loss through Q1 alone (line 236); one Adam (TensorFlow 1's) for "
            "Q1, Q2 and V together, one for the policy and one for the entropy coefficient, all three from the "
            "step's starting parameters (lines 232-291 and 341); the Gaussian log-prob with EPS = 1e-6 added to the "
            "std in its denominator (policies.py lines 14-25); training from num_timesteps >= learning_starts "
            "(sac.py lines 455-457); every layer initialised as `tf.layers.dense` (Glorot-uniform kernels, zero "
            "biases: common/tf_layers.py line 57, sac/policies.py lines 198, 201, 242, 252 and 256).",
            "Table 2's SAC cells (20.4% and, with exploring starts, 61.0% in the paper; the fused reproduction's "
            "SAC covers 12.0% and 66.5%, means of 22 runs; SB2's init alone moved SAC to 14.5% from 11.1% and "
            "SAC + ES to 66.2% from 65.9% on seeds 0-10, `sac_init_fused`). Does SB2's SAC bring either cell to "
            "the paper's, and do the paper's SAC claims (PPS beats SAC; SAC gains from exploring starts; PPS about "
            "equal to SAC + ES) change?",
            (Variant("sac_sb2", "SAC, SB2's SAC v1 and init (fused)", ("sac", False),
                     {"backend": "fused", "init": "sb2", "sac_algorithm": "sb2"}),
             Variant("sac_es_sb2", "SAC + ES, SB2's SAC v1 and init (fused)", ("sac", True),
                     {"backend": "fused", "init": "sb2", "sac_algorithm": "sb2"})),
            source=_SB2,
        ),
        Ablation(
            "ddpg_sb2_nets",
            "DDPG on the fused backend with SB2's DDPG networks (`DDPG(net_init=\"sb2\")`, "
            "`pathrl.rl.fused.ddpg`; stable_baselines/ddpg/policies.py, FeedForwardPolicy): hidden layers as "
            "`tf.layers.dense`'s default, Glorot-uniform kernels and zero biases (lines 135-139 and 156-160), "
            "output kernels uniform in ±3e-3 with zero biases (lines 140-142, the actor's under its tanh, and "
            "165-167, the critic's), and the critic reading the observation alone in its first layer with the "
            "action concatenated after it (lines 161-162), against the fused reproduction's DDPG (SB3's networks: "
            "PyTorch's `nn.Linear` init, uniform non-zero biases, the action at the critic's input): the networks "
            "are the one change. With zero biases and no action noise the actor outputs exactly 0 at the start "
            "state (0, 0) and its ReLU layers pass no gradient there (as sbx's DDPG, "
            "`pathrl.rl.backends.SBX_DIFFERENCES`), so without exploring starts the run is expected never to leave "
            "(0, 0) (`tests/test_fused_ddpg.py`).",
            "Table 2's DDPG cells (15.5% and, with exploring starts, 59.0% in the paper; the fused reproduction's "
            "DDPG covers 16.2% and 64.8%, means of 22 runs) and Figure 3's DDPG claims (PPS beats DDPG; DDPG scores "
            "higher without exploring starts than with them). Do SB2's networks move either cell toward the paper's?",
            (Variant("ddpg_sb2nets", "DDPG, SB2's networks (fused)", ("ddpg", False), {"backend": "fused", "init": "sb2"}),
             Variant("ddpg_es_sb2nets", "DDPG + ES, SB2's networks (fused)", ("ddpg", True),
                     {"backend": "fused", "init": "sb2"})),
            source=_SB2,
        ),
        Ablation(
            "ddpg_sb2_noise",
            "DDPG with SB2's DDPG networks (as `ddpg_sb2_nets`) and Gaussian action noise of sigma "
            f"{SB2_NETS_NOISE_SIGMA:g}, clipped to the action bounds (`noise_sigma`; Spinning Up's `act_noise` "
            "default), against the fused reproduction's DDPG (SB3's networks, no noise: SB2's default "
            "`action_noise=None`, stable_baselines/ddpg/ddpg.py line 201). Without noise SB2's networks never leave "
            "(0, 0) (`ddpg_sb2_nets`: 0.0% coverage at 11 seeds), so the paper's DDPG, which covered 15.5%, must have "
            "moved somehow. The paper gives no noise; this sigma is one guess, not the paper's setting.",
            "Table 2's DDPG cells (15.5% and 59.0% in the paper; the fused reproduction's 16.2% and 64.8%) and Figure "
            "3's DDPG claims: do SB2's networks with some noise give the paper's cells?",
            (Variant("ddpg_sb2nets_noise", f"DDPG, SB2's networks, noise {SB2_NETS_NOISE_SIGMA:g} (fused)",
                     ("ddpg", False), {"backend": "fused", "init": "sb2", "noise_sigma": SB2_NETS_NOISE_SIGMA}),
             Variant("ddpg_es_sb2nets_noise", f"DDPG + ES, SB2's networks, noise {SB2_NETS_NOISE_SIGMA:g} (fused)",
                     ("ddpg", True), {"backend": "fused", "init": "sb2", "noise_sigma": SB2_NETS_NOISE_SIGMA})),
            source=_SB2,
        ),
    )
}


# ------------------------------------------------------------------------------- the budget run
def discounted_rollout_return(model, gamma: float = GAMMA, steps: int = MC_STEPS, start=(0.0, 0.0)) -> float:
    """The Monte-Carlo discounted return of ``model``'s deterministic policy from ``start`` over
    ``steps`` env steps (the double integrator never terminates): what its Q(s0, pi(s0)) should
    approach, up to SAC's entropy bonus."""
    from pathrl.bellman import discounted_return
    from pathrl.envs.double_integrator import DoubleIntegratorEnv

    env = DoubleIntegratorEnv(max_episode_steps=steps)
    obs, _ = env.reset(seed=0)
    env.state = np.asarray(start, dtype=np.float64)
    obs = env.state.astype(np.float32)
    rewards = []
    for _ in range(steps):
        action, _ = model.predict(obs, deterministic=True)
        obs, r, _, _, _ = env.step(action)
        rewards.append(r)
    return discounted_return(rewards, gamma)


def run_pps_budget(seed: int, steps: int, budgets=(100_000, 300_000, 1_000_000), every: int = 1000,
                   mc_every: int = 10_000, horizon: int = 10, progress: bool = False,
                   backend: str | None = None) -> dict:
    """One PPS run (the reproduction's tree of ``steps`` transitions and SAC at the paper's settings)
    trained offline for ``max(budgets)`` gradient steps. Every ``every`` steps: one deterministic
    evaluation episode from (0, 0) (the env and the policy are deterministic, so one is the
    episode) and the critic's Q(s0, pi(s0)); every ``mc_every`` steps the Monte-Carlo discounted
    return over :data:`MC_STEPS` steps. A budget's score is Figure 3's: the mean of the
    :data:`~pathrl.experiments.exploration.N_EVAL` evaluations ending at it (``every`` apart, as
    :func:`~pathrl.experiments.exploration.run_pps` scores at its budget). Probing takes no gradient
    step, so stopping the training at any traced step gives the same policy. ``backend`` is SAC's
    (None: the faster installed, :func:`~pathrl.rl.backends.check_backend`); the result records it."""
    from pathrl.analysis.evaluation import evaluate_episode
    from pathrl.envs.double_integrator import DoubleIntegratorEnv
    from pathrl.planning.rrt import grow_lqr_rrt
    from pathrl.rl.backends import backend_of, check_backend, sac_entropy_coef, sac_q_value
    from pathrl.rl.pps import critic_settled_step, fill_replay_buffer, make_pps_agent, train_offline

    steps = check_int("steps", steps, low=EPISODE_STEPS)
    every = check_int("every", every, low=1)
    mc_every = check_int("mc_every", mc_every, low=every)
    budgets = sorted({check_int("budget", b, low=every) for b in budgets})
    if any(b % every for b in budgets) or mc_every % every:
        raise ValueError(f"budgets and mc_every must be multiples of every={every}, got {budgets}, {mc_every}")
    started_at, t0 = time.time(), time.perf_counter()
    dataset = grow_lqr_rrt(steps, seed=seed, horizon=horizon, progress=progress)
    model = make_pps_agent(len(dataset), seed=seed, backend=check_backend(backend, "sac", steps))
    fill_replay_buffer(model, dataset)
    eval_env = DoubleIntegratorEnv()
    trace: list[dict] = []

    def probe(m, step):
        ep = evaluate_episode(m, eval_env)
        row = {"step": step, "return": float(ep["return"]), "goal": ep["goal"], "q_s0": sac_q_value(m),
               "ent_coef": sac_entropy_coef(m)}
        if step % mc_every == 0:
            row["mc_return"] = discounted_rollout_return(m)
        trace.append(row)

    top = budgets[-1]
    train_offline(model, top, range(every, top + 1, every), probe, progress=progress)
    steps_traced = [r["step"] for r in trace]
    q = [r["q_s0"] for r in trace]
    window = min(10_000, max(every, top // 10))  # quick mode: a window its budgets can hold
    rule = critic_settled_step(steps_traced, q, window=window, cap=top)
    rule_step = max(rule, N_EVAL * every)
    scores = {str(b): _budget_score(trace, b, every) for b in budgets}
    return {
        "algo": "pps",
        "exploring_starts": False,
        "seed": seed,
        "steps": steps,
        "horizon": horizon,
        "backend": backend_of(model),
        "budgets": budgets,
        "every": every,
        "trace": trace,
        "scores": scores,
        "rule_window": window,
        "rule_step": rule_step,
        "rule_score": _budget_score(trace, rule_step, every),
        "rrt_seconds": None,
        "train_seconds": time.perf_counter() - t0,
        "seconds_per_step": (time.perf_counter() - t0) / steps,
        "started_at": started_at,
        "finished_at": time.time(),
    }


def _budget_score(trace: list[dict], budget: int, every: int) -> dict:
    """Figure 3's score at ``budget``: the mean return of the ``N_EVAL`` traced evaluations ending
    there, how many of them end at G2, and the critic against the Monte-Carlo return at the
    nearest traced step at or before it."""
    by_step = {r["step"]: r for r in trace}
    picks = [by_step[s] for s in range(budget - (N_EVAL - 1) * every, budget + 1, every) if s in by_step]
    mc = [r for r in trace if "mc_return" in r and r["step"] <= budget]
    return {
        "score": float(np.mean([r["return"] for r in picks])),
        "n_g2": sum(r["goal"] == "G2" for r in picks),
        "reaches_g2": 2 * sum(r["goal"] == "G2" for r in picks) >= len(picks),
        "q_s0": by_step[budget]["q_s0"] if budget in by_step else None,
        "mc_return": mc[-1]["mc_return"] if mc else None,
    }


# ------------------------------------------------------------------------------- jobs and controls
def _control_job(method: tuple, seed: int, steps: int, control_dirs=(), drop=()) -> Job:
    """The reproduction's job for ``method`` (``(algo, exploring starts)``) and ``seed``, without
    the job arguments in ``drop``. A run
    already finished in one of ``control_dirs`` keeps the backend that made it, as a resumed
    reproduction does, so that a variant (which takes its control's arguments) runs on the same backend."""
    from pathrl.experiments.exploration import _keep_finished_backends

    (job,) = make_jobs([seed], steps, [method])
    job = Job(job.name, job.fn, {k: v for k, v in job.kwargs.items() if k not in drop})
    for d in control_dirs:
        (kept,) = _keep_finished_backends([job], Path(d))
        if _find_control(kept, [Path(d)]) is not None:
            return kept
    return job


def ablation_jobs(name: str, seeds, steps: int, control_dirs=()) -> list[tuple[Variant, Job, Job]]:
    """``(variant, its job, its control's job)`` for every variant of ablation ``name`` and seed;
    controls finished in ``control_dirs`` keep their backend (:func:`_control_job`)."""
    if name not in ABLATIONS:
        raise ValueError(f"ablation must be one of {sorted(ABLATIONS)}, got {name!r}")
    out = []
    for seed in seeds:
        for v in ABLATIONS[name].variants:
            control = _control_job(v.control, seed, steps, control_dirs, v.control_drop)
            if v.fn.endswith("run_pps_budget"):
                kw = {"seed": seed, "steps": steps}
                if steps < 100_000:  # quick mode: budgets a smoke run can reach
                    kw.update(budgets=[10 * steps // 100, 20 * steps // 100, 40 * steps // 100], every=steps // 100,
                              mc_every=5 * steps // 100)
            else:
                kw = {**control.kwargs, **{k: x.of(steps) if isinstance(x, PerStep) else x for k, x in v.change.items()}}
                if "method" not in v.change:
                    kw.pop("method", None)
            out.append((v, Job(f"{v.key}-s{seed:02d}", v.fn, kw), control))
    return out


def _find_control(job: Job, dirs: list[Path]) -> dict | None:
    for d in dirs:
        r = load_result(d, job.name)
        if r is not None and r.get("job", {}).get("kwargs") == job.kwargs:
            return r
    return None


def reproduce_ablation(name: str, seeds=None, steps=None, jobs=None, quick=False, out=None, controls=None,
                       progress=True, report_only=False, first_seed: int = 0) -> dict:
    """Run (or resume) ablation ``name`` and write its table and figure into ``out`` (default
    ``results/exploration/ablations/<name>``; quick: ``results/exploration-quick/ablations/<name>``).
    ``seeds`` defaults to 5 (quick: 1), from ``first_seed`` on (a test on seeds that chose nothing),
    ``steps`` to the reproduction's 1e5 (quick: 1000).
    Controls come from ``controls`` (default ``results/exploration``; never in quick mode) when
    a run with exactly the control's job arguments is there, else they run into ``out`` too.
    Returns the summary written to ``summary.json``."""
    if name not in ABLATIONS:
        raise ValueError(f"ablation must be one of {sorted(ABLATIONS)}, got {name!r}")
    quick = bool(quick) or quick_mode()
    n_seeds = check_int("seeds", seeds, low=1) if seeds is not None else (1 if quick else 5)
    steps = check_int("steps", steps, low=EPISODE_STEPS) if steps is not None else (1000 if quick else 100_000)
    n_jobs = 1 if jobs is None else check_int("jobs", jobs, low=1)
    first_seed = check_int("first_seed", first_seed, low=0)
    base = Path("results/exploration-quick" if quick else "results/exploration")
    out = Path(out) if out is not None else base / "ablations" / name
    out.mkdir(parents=True, exist_ok=True)
    control_dirs = [out] + ([] if quick else [Path(controls) if controls is not None else Path("results/exploration")])
    triples = ablation_jobs(name, range(first_seed, first_seed + n_seeds), steps, control_dirs)
    to_run = [job for _, job, _ in triples]
    also = [_control_job(m, s, steps, control_dirs) for s in range(first_seed, first_seed + n_seeds)
            for m in ABLATIONS[name].extra.get("also_runs", ())]
    for control in [c for _, _, c in triples] + also:
        if _find_control(control, control_dirs) is None and control.name not in {j.name for j in to_run}:
            to_run.append(control)
    if report_only:
        results = {j.name: load_result(out, j.name) for j in to_run}
    else:
        results = run_jobs(to_run, out, n_jobs=n_jobs, progress=progress, desc=f"ablation {name}")
    pairs = []
    for v, job, control in triples:
        pairs.append((v, job.kwargs["seed"], results.get(job.name), _find_control(control, control_dirs)))
    from pathrl.experiments.exploration_ablation_report import write_ablation

    shown = None if quick else str(relative_to_cwd(control_dirs[-1]))
    return write_ablation(ABLATIONS[name], pairs, out, steps=steps, n_seeds=n_seeds, command=_command(
        name, n_seeds, steps, n_jobs, quick, out, None if controls is None else shown, first_seed),
        controls=shown or str(relative_to_cwd(out)), control_dirs=control_dirs)


def _command(name, n_seeds, steps, n_jobs, quick, out, controls=None, first_seed=0) -> str:
    import shlex

    parts = ["pathrl", "reproduce", "exploration", "--ablation", name, "--seeds", str(n_seeds)]
    parts += (["--first-seed", str(first_seed)] if first_seed else []) + ["--steps", str(steps), "--jobs", str(n_jobs)]
    parts += (["--quick"] if quick else []) + ["--out", str(relative_to_cwd(out))]
    return shlex.join(parts + (["--controls", controls] if controls is not None else []))
